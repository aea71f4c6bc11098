"""The full task (gym_pour/Pour*Full-v0): actuated grippers, a free bottle held by friction, the hold's grading."""

import math

import gymnasium as gym
import numpy as np
import pytest

import gym_pour  # noqa: F401
from gym_pour import grading
from gym_pour.drivers import grasp_tcp_in_bottle
from gym_pour.errors import PourEnvError
from gym_pour.oracle import CLOSE_S, approach_path, run_oracle, tcp_action
from gym_pour.transforms import make_T


@pytest.fixture(scope="module")
def franka_full():
    env = gym.make("gym_pour/PourFrankaFull-v0", n_grains=8, obs_every=0)
    yield env
    env.close()


def _grasp(env, seed=0):
    u = env.unwrapped
    obs, info = env.reset(seed=seed)
    T0 = info["T_world_bottle"]
    Tg = T0 @ grasp_tcp_in_bottle(u.robot, u.configuration, u.bottle_spec)
    for T in approach_path(info["T_world_tcp"], Tg, u.bottle_spec.height_m, 0.1):
        info = env.step(tcp_action(T, 0.0))[4]
    for _ in range(int(round(CLOSE_S / 0.1))):
        info = env.step(tcp_action(Tg, 1.0))[4]
    return T0, Tg, info


def test_the_arm_starts_at_home_with_the_gripper_open_and_the_bottle_free_on_the_table(franka_full):
    u = franka_full.unwrapped
    obs, info = franka_full.reset(seed=0)
    assert u.full_task and u.T_bottle_tcp is None
    np.testing.assert_allclose(info["q"], u.robot.home_rad, atol=0.02)
    assert info["gripper_opening_m"] == pytest.approx(u.robot.gripper.stroke_m, abs=1e-3)
    assert obs["agent_pos"][-1] == pytest.approx(info["gripper_opening_m"], abs=1e-6)
    assert abs(info["T_world_bottle"][2, 3]) < 0.002 and info["pads_touching"] == [False, False]
    assert info["placed_upright"] and not info["task_success"]  # standing, but nothing was poured


def test_the_gripper_closes_on_the_bottle_and_lifts_it_by_friction(franka_full):
    T0, Tg, info = _grasp(franka_full)
    assert info["pads_touching"] == [True, True] and info["hold"]["grasped"]
    opening = info["gripper_opening_m"]
    assert opening == pytest.approx(franka_full.unwrapped.bottle_spec.body_outer_radius_m, abs=0.003)
    up = Tg.copy()
    up[2, 3] += 0.15
    for k in range(1, 16):
        T = Tg.copy()
        T[2, 3] += 0.15 * k / 15
        info = franka_full.step(tcp_action(T, 1.0))[4]
    for _ in range(5):
        info = franka_full.step(tcp_action(up, 1.0))[4]
    assert info["T_world_bottle"][2, 3] > 0.13  # it came up with the hand
    assert info["hold"]["slip_m"] < 0.01 and not info["hold"]["dropped"]
    # opening the hand drops it: a real outcome of its own
    for _ in range(6):
        info = franka_full.step(tcp_action(up, 0.0))[4]
    assert info["hold"]["dropped"]


def test_the_drivers_ik_check_follows_a_reachable_path_and_not_an_unreachable_one(franka_full):
    """``follows`` (the oracle's check of its carried path): IK from the joints now, nothing moves."""
    from gym_pour.oracle import PATH_LIMIT_MARGIN_RAD

    u = franka_full.unwrapped
    obs, info = franka_full.reset(seed=0)
    T = info["T_world_tcp"]
    lower = T.copy()
    lower[2, 3] -= 0.05
    q = u._driver.data.qpos[:u.robot.n_joints].copy()
    assert u._driver.follows([T, lower], PATH_LIMIT_MARGIN_RAD)
    far = T.copy()
    far[0, 3] += 2.0  # two metres out: beyond the arm's reach
    assert not u._driver.follows([T, far], PATH_LIMIT_MARGIN_RAD)
    np.testing.assert_array_equal(u._driver.data.qpos[:u.robot.n_joints], q)  # the arm did not move


def test_full_task_actions_are_checked(franka_full):
    franka_full.reset(seed=0)
    with pytest.raises(PourEnvError, match=r"shape \(8,\).*lifted protocol"):
        franka_full.step(np.zeros(7, np.float32))
    bad = franka_full.unwrapped.hold_action()
    bad[7] = np.nan
    with pytest.raises(PourEnvError, match="gripper command"):
        franka_full.step(bad)


def test_the_full_task_starts_on_the_table():
    env = gym.make("gym_pour/PourFrankaFull-v0", n_grains=4, start_lift_m=0.09)
    with pytest.raises(PourEnvError, match="lifted protocol"):
        env.reset(seed=0)
    with pytest.raises(PourEnvError, match="human demonstrator"):
        gym.make("gym_pour/PourHuman-v0", protocol="full")


def _T(z=0.0, tilt_deg=0.0, x=0.0):
    c, s = math.cos(math.radians(tilt_deg)), math.sin(math.radians(tilt_deg))
    return make_T(np.array([[1, 0, 0], [0, c, -s], [0, s, c]]), [x, 0.0, z])


def test_grasp_monitor_measures_slip_against_the_settled_grasp():
    m = grading.GraspMonitor(0.1)
    hand = _T(0.3)
    for _ in range(3):  # 0.3 s of a two-pad hold sets the reference
        m.update(hand, _T(0.2), (True, True), True)
    assert m.grasped and m.slip_m == 0.0
    m.update(hand, _T(0.18, tilt_deg=12.0), (True, True), True)
    assert m.slip_m == pytest.approx(0.02) and m.slip_deg == pytest.approx(12.0)
    assert m.hold_outcome() == "slipped"


def test_grasp_monitor_tells_a_drop_from_a_release_and_a_bottle_knocked_over():
    m = grading.GraspMonitor(0.1)
    m.update(_T(0.3), _T(0.003), (False, False), False)  # released on the table: not dropped
    assert not m.dropped and m.placed_upright(_T(0.003), (False, False))
    assert not m.placed_upright(_T(0.003, tilt_deg=15.0), (False, False))
    assert not m.placed_upright(_T(0.003), (True, False))  # still touched by a pad: not released
    m.update(_T(0.3), _T(0.1), (False, False), False)
    assert m.dropped and m.hold_outcome() == "dropped"
    k = grading.GraspMonitor(0.1)
    k.update(_T(0.3), _T(0.02, tilt_deg=80.0), (False, False), False)
    assert k.knocked_over and k.hold_outcome() == "knocked_over"


@pytest.mark.slow
@pytest.mark.parametrize("arm, configuration", [("Franka", "A1->C1"), ("Franka", "C2->A1"), ("Kinova", "A2->C2"),
                                               ("UR5e", "B1->A2")])
def test_the_oracle_does_the_whole_task(arm, configuration):
    env = gym.make(f"gym_pour/Pour{arm}Full-v0", obs_every=0)
    info = run_oracle(env, seed=0, options={"configuration": configuration})
    assert info["is_success"] and info["placed_upright"] and info["task_success"], info["outcome"]
    env.close()


def test_a_slippery_grasp_lets_the_bottle_slip_physically():
    """grasp_slip in the full task: the pads' friction drops at the trigger and the physics makes the slip."""
    env = gym.make("gym_pour/PourFrankaFull-v0", n_grains=8, obs_every=0,
                   grasp_slip={"pad_friction": 0.002, "at": 40})
    T0, Tg, info = _grasp(env)
    for k in range(1, 16):
        T = Tg.copy()
        T[2, 3] += 0.15 * k / 15
        info = env.step(tcp_action(T, 1.0))[4]
    assert info["perturbations"]["grasp_slip"]["pad_friction"] == 0.002
    assert info["hold"]["slip_m"] > 0.02 or info["hold"]["dropped"]  # it slid down out of the pinch
    _, info = env.reset(seed=0)  # the next episode's pads are rubber again
    assert env.unwrapped.model.geom_friction[env.unwrapped._driver.pad_geoms[0], 0] == pytest.approx(1.0)
    with pytest.raises(PourEnvError, match="physical"):
        env.reset(seed=0, options={"grasp_slip": {"offset_m": [0, 0, -0.01], "at": 3}})
    env.close()
    lifted = gym.make("gym_pour/PourFranka-v0", n_grains=4, grasp_slip={"pad_friction": 0.1, "at": 3})
    with pytest.raises(PourEnvError, match="lifted protocol"):
        lifted.reset(seed=0)
