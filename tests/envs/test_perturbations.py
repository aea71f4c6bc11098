"""Perturbations as reset options (perturbations.py), each in a real small MuJoCo episode:
the cup really slides and stays, a slipped bottle stays slipped with its grains, the first
frame is noisier than the later ones; all reported in info and checked up front."""

import math

import gymnasium as gym
import numpy as np
import pytest

import gym_pour
from gym_pour import PourEnvError, grading
from gym_pour.perception import project
from gym_pour.transforms import inv_T, make_T, rot_axis, tilt_angle


def _hold(env):
    return env.unwrapped.bottle_pose()


def _grains_in_cup_and_bottle(u, n_cup):
    c = u.T_world_cup[:3, 3]
    b = u.info_T_world_bottle()[:3, 3]
    n = u.n_grains
    pts = [c + [0.018 * math.cos(2 * i), 0.018 * math.sin(2 * i), 0.012 + 0.011 * (i // 3)] for i in range(n_cup)]
    pts += [b + [0.0, 0.0, 0.012 + 0.011 * i] for i in range(n - n_cup)]
    u.set_grain_positions(np.array(pts))


def test_cup_shift_at_a_step_moves_the_cup_its_grains_and_the_observation():
    env = gym.make("gym_pour/PourFranka-v0", n_grains=6, configuration="A2->C2", depth_noise_std=0.0)
    shift = (0.05, -0.03)
    obs, info = env.reset(seed=0, options={"cup_shift": {"offset_m": shift, "at": 2, "duration_s": 0.3}})
    u = env.unwrapped
    assert info["perturbations"] == {"cup_shift": None}
    _grains_in_cup_and_bottle(u, 3)
    c0, cloud0 = u.T_world_cup[:3, 3].copy(), obs["particles.cup"].mean(0)
    in_cup0 = u.grain_positions()[:3]
    for k in range(8):
        obs, r, term, trunc, info = env.step(_hold(env))
        rep = info["perturbations"]["cup_shift"]
        if k < 2:
            assert rep is None and np.allclose(info["T_world_cup"][:3, 3], c0)
    assert rep["step"] == 2 and rep["trigger"] == "step 2" and rep["done"]
    assert rep["done_time_s"] - rep["time_s"] == pytest.approx(0.3, abs=0.003)
    moved = np.array([*shift, 0.0])
    np.testing.assert_allclose(info["T_world_cup"][:3, 3], c0 + moved, atol=1e-9)
    np.testing.assert_allclose(u.data.xpos[u._sim.cup_body], c0 + moved, atol=1e-9)  # the MuJoCo body itself
    assert info["grains"]["in_cup"] == 3 and info["sim_fault"] == ""  # carried along
    np.testing.assert_allclose((u.grain_positions()[:3] - in_cup0)[:, :2].mean(0), shift, atol=0.01)
    np.testing.assert_allclose(obs["particles.cup"].mean(0)[:2] - cloud0[:2], shift, atol=0.01)
    for _ in range(5):  # and it stays there
        obs, r, term, trunc, info = env.step(_hold(env))
    np.testing.assert_allclose(u.data.xpos[u._sim.cup_body], c0 + moved, atol=1e-9)
    env.close()


def test_cup_shift_at_tilt_onset():
    env = gym.make("gym_pour/PourFranka-v0", n_grains=4, obs_every=0, configuration="A2->C2")
    env.reset(seed=0, options={"cup_shift": {"offset_m": (0.04, 0.0), "at": "tilt_onset", "tilt_deg": 20.0}})
    u = env.unwrapped
    T0 = u.info_T_world_bottle()
    tilts, fired = [], None
    for k in range(12):  # tilt the bottle by 4 deg per step about the world x axis
        T = T0.copy()
        T[:3, :3] = rot_axis([1.0, 0.0, 0.0], math.radians(4.0 * (k + 1))) @ T0[:3, :3]
        obs, r, term, trunc, info = env.step(np.concatenate([T[:3, 3], gym_pour.transforms.mat_to_quat(T[:3, :3])]))
        tilts.append(math.degrees(tilt_angle(info["T_world_bottle"][:3, :3])))
        if fired is None and info["perturbations"]["cup_shift"] is not None:
            fired = k
    rep = info["perturbations"]["cup_shift"]
    assert rep["trigger"] == "tilt onset (20 deg)" and 20.0 < rep["tilt_deg"] < 21.0
    assert tilts[fired - 1] < 20.0 <= tilts[fired] + 1.0 and rep["step"] == fired
    env.close()


def test_grasp_slip_changes_the_grasp_for_good_and_carries_the_grains():
    env = gym.make("gym_pour/PourFranka-v0", n_grains=10, obs_every=0, configuration="A2->C2", start_lift_m=0.09)
    slip = {"offset_m": (0.0, 0.0, -0.02), "rotation_deg": (0.0, 8.0, 0.0), "at": 3}
    obs, info = env.reset(seed=0, options={"grasp_slip": slip})
    u = env.unwrapped
    T_bt = u.T_bottle_tcp.copy()

    def tcp_bottle():
        return inv_T(u._driver.T_world_tcp()) @ u.info_T_world_bottle()

    np.testing.assert_allclose(tcp_bottle(), inv_T(T_bt), atol=1e-9)
    target = _hold(env)
    for _ in range(3):
        obs, r, term, trunc, info = env.step(target)
    in_bottle_before = grading.in_bottle_mask(u.grain_positions(), u.info_T_world_bottle(), u.bottle_spec).sum()
    assert info["perturbations"]["grasp_slip"] is None and in_bottle_before == 10
    obs, r, term, trunc, info = env.step(target)
    rep = info["perturbations"]["grasp_slip"]
    assert rep["step"] == 3 and rep["grains_moved"] == 10
    c = T_bt[:3, 3]  # the grasp point
    S = make_T(np.eye(3), np.array(slip["offset_m"]) + c) @ make_T(rot_axis([0, 1, 0], math.radians(8.0))) \
        @ make_T(np.eye(3), -c)
    np.testing.assert_allclose(rep["T_tcp_bottle"], inv_T(T_bt) @ S, atol=1e-12)
    for _ in range(10):
        obs, r, term, trunc, info = env.step(target)
    np.testing.assert_allclose(tcp_bottle(), inv_T(T_bt) @ S, atol=1e-9)  # the bottle stays slipped in the hand
    assert info["grains"]["in_bottle"] == 10 and info["sim_fault"] == ""  # the grains moved with it
    np.testing.assert_array_equal(u.T_bottle_tcp, T_bt)  # the arm still maps actions through the old grasp
    # the bottle hangs 2 cm lower (and turned) than commanded: where the slipped grasp puts it
    assert np.linalg.norm(info["T_world_bottle"][:3, 3] - target[:3]) > 0.015
    env.reset(seed=0)  # the next episode starts with the original grasp
    np.testing.assert_allclose(tcp_bottle(), inv_T(T_bt), atol=1e-9)
    env.close()


def _cloud_depth_error(u, cloud):
    """Per point: its depth minus the rendered (noise-free) depth at its pixel."""
    cam = u.camera_info()
    _, depth, _ = u.render_views()
    uv, z = project(cloud.astype(float), cam["K"], cam["T_world_cam"])
    px = np.round(uv).astype(int)
    return z - depth[px[:, 1], px[:, 0]]


def test_first_frame_noise_scales_only_the_first_observation():
    env = gym.make("gym_pour/PourKinova-v0", n_grains=4, configuration="A2->B2", n_particles=400,
                   depth_noise_std=0.002)
    obs, info = env.reset(seed=0, options={"first_frame_noise": 10.0})
    u = env.unwrapped
    assert info["perturbations"]["first_frame_noise"] == {"step": 0, "factor": 10.0, "depth_noise_std": 0.02}
    first = np.std(_cloud_depth_error(u, obs["particles.cup"]))
    obs, r, term, trunc, info = env.step(_hold(env))
    later = np.std(_cloud_depth_error(u, obs["particles.cup"]))
    assert 6.0 < first / later < 14.0, (first, later)
    env.close()


def test_no_perturbation_leaves_the_episode_as_it_was():
    env = gym.make("gym_pour/PourHuman-v0", n_grains=4, obs_every=0, image_size=(32, 32))
    o1, i1 = env.reset(seed=3)
    o2, i2 = env.reset(seed=3, options={"cup_shift": None, "grasp_slip": None, "first_frame_noise": None})
    assert "perturbations" not in i1 and "perturbations" not in i2
    for k in o1:
        np.testing.assert_array_equal(o1[k], o2[k])
    with pytest.raises(PourEnvError, match="grasp_slip is for the robot envs"):
        env.reset(seed=0, options={"grasp_slip": {"at": 3}})
    o3, i3 = env.reset(seed=3, options={"cup_shift": {"offset_m": (0.03, 0.0), "at": "tilt_onset"}})
    assert i3["perturbations"] == {"cup_shift": None}  # the human demonstrator's cup can move too
    env.close()
