"""The arms' Cartesian motion limits (control.MotionLimiter, robots.MotionLimits): a reference
within them passes bit for bit, a faster one is held to them, and random actions no longer push
grains through the walls."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import gym_pour  # noqa: F401
from gym_pour import robots, scene
from gym_pour.control import MotionLimiter

DT = scene.TIMESTEP_S


def test_published_limits_are_the_arms():
    assert robots.PANDA.motion_limits == robots.PANDA_LIMITS
    assert (robots.PANDA_LIMITS.v_m_s, robots.PANDA_LIMITS.w_rad_s) == (1.7, 2.5)
    assert (robots.GEN3_LIMITS.v_m_s, robots.GEN3_LIMITS.w_rad_s) == (0.5, 1.2218)


def test_reference_within_limits_passes_unchanged():
    lim = MotionLimiter(1.7, 13.0, 2.5, 25.0, DT)
    lim.reset(np.zeros(3), np.eye(3))
    for k in range(50):
        t = k * DT
        p, v, a = np.array([0.1 * t * t, 0, 0]), np.array([0.2 * t, 0, 0]), np.array([0.2, 0, 0])
        R, w, al = Rotation.from_rotvec([0, 0, 0.5 * t]).as_matrix(), np.array([0, 0, 0.5]), np.zeros(3)
        out = lim.filter(p, v, a, R, w, al)
        assert out[-1] is False and all(x is y for x, y in zip(out[:6], (p, v, a, R, w, al)))


def test_jump_is_held_to_the_limits_and_rejoins():
    v_max, a_max, w_max, al_max = 0.5, 13.0, 1.2218, 25.0
    lim = MotionLimiter(v_max, a_max, w_max, al_max, DT)
    lim.reset(np.zeros(3), np.eye(3))
    p_goal, R_goal, z = np.array([0.3, -0.2, 0.1]), Rotation.from_rotvec([0.0, 1.5, 0.0]).as_matrix(), np.zeros(3)
    ps, vs, ws, limited = [], [], [], []
    for _ in range(1500):  # 3 s
        p, v, a, R, w, al, lim_now = lim.filter(p_goal, z, z, R_goal, z, z)
        ps.append(p), vs.append(v), ws.append(w), limited.append(lim_now)
        assert np.linalg.norm(v) <= v_max + 1e-12 and np.linalg.norm(a) <= a_max + 1e-9
        assert np.linalg.norm(w) <= w_max + 1e-12 and np.linalg.norm(al) <= al_max + 1e-9
    assert limited[0] and not limited[-1] and lim.synced  # rejoined the (still) target
    d = np.linalg.norm(p_goal)
    first = np.argmax(np.linalg.norm(np.array(ps) - p_goal, axis=1) < 1e-4)
    assert d / v_max < first * DT < d / v_max + 0.1  # as fast as the speed limit allows
    along = np.array(ps) @ (p_goal / d)
    assert along.max() < d + 1e-3  # no overshoot beyond 1 mm
    np.testing.assert_allclose(ps[-1], p_goal, atol=1e-12)


@pytest.mark.parametrize("arm", ["franka", "kinova"])
def test_env_holds_the_tcp_to_the_limits_and_reports_it(arm):
    env = gym.make(f"gym_pour/Pour{arm.capitalize()}-v0", n_grains=10, obs_every=0, configuration="A2->C2")
    obs, info = env.reset(seed=0)
    u = env.unwrapped
    lim = u.robot.motion_limits
    assert info["motion_limits"]["v_m_s"] == lim.v_m_s and info["speed_limited_steps"] == 0
    slow = u.bottle_pose()
    slow[2] += 0.005  # 5 mm in 0.1 s: within the limits
    obs, r, term, trunc, info = env.step(slow)
    assert not info["speed_limited"]
    far = slow.copy()
    far[2] += 0.25  # 25 cm up in one 0.1 s step: 2.5 m/s asked
    speeds, physics_step = [], u._physics_step

    def step_and_measure(hold=False):  # the TCP's speed after every physics step
        physics_step(hold)
        v = np.zeros(6)
        mujoco.mj_objectVelocity(u.model, u.data, mujoco.mjtObj.mjOBJ_SITE, u._tcp_site, v, 0)
        speeds.append(np.linalg.norm(v[3:]))

    u._physics_step = step_and_measure
    for _ in range(12):
        obs, r, term, trunc, info = env.step(far)
        assert not term
    assert len(speeds) == 12 * u.n_substeps
    assert info["speed_limited_steps"] >= 3 and max(speeds) < 1.15 * lim.v_m_s, max(speeds)
    assert max(speeds) > 0.5 * lim.v_m_s  # fast (the joints' speed limits may hold it back more)
    assert np.linalg.norm(info["T_world_bottle"][:3, 3] - far[:3]) < 0.01  # and it gets there
    env.close()


@pytest.mark.parametrize("arm", ["franka", "kinova"])
def test_random_actions_keep_grains_in_their_containers(arm):
    """Uniform random actions (the whole action space, a new pose every 0.1 s): before the
    limits, 8 of 10 such 50-step episodes per arm ended in a simulation fault."""
    env = gym.make(f"gym_pour/Pour{arm.capitalize()}-v0", n_grains=30, obs_every=0)
    faults = []
    for seed in range(3):
        env.reset(seed=seed, options={"configuration": (7 * seed + 14) % 24})
        env.action_space.seed(seed)
        for _ in range(30):
            obs, r, term, trunc, info = env.step(env.action_space.sample())
            if term:
                break
        faults.append(info["sim_fault"])
        assert info["speed_limited_steps"] > 10
    assert faults == ["", "", ""], faults
    env.close()
