"""The three registered environments: spaces, check_env, LeRobot conventions, bad input,
the human demonstrator's phases."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gym_pour
from gym_pour import PourEnvError
from gym_pour.transforms import tilt_angle

IDS = list(gym_pour.ENV_IDS)


@pytest.mark.parametrize("env_id", IDS)
def test_spaces_check_env_and_conventions(env_id):
    env = gym.make(env_id, n_grains=8)
    assert isinstance(env, gym.wrappers.TimeLimit) and env.spec.max_episode_steps > 0
    u = env.unwrapped
    check_env(u, skip_render_check=False)
    obs, info = env.reset(seed=1)
    space = env.observation_space
    assert set(space.spaces) == {"particles.bottle", "particles.cup", "pixels", "agent_pos"}
    assert obs in space
    assert obs["particles.bottle"].shape == (64, 3) and obs["particles.bottle"].dtype == np.float32
    assert obs["pixels"].dtype == np.uint8 and obs["pixels"].shape == (120, 160, 3)
    n_joints = 7 if u.robot is None else u.robot.n_joints + int(u.full_task)  # the human: 7 zeros; + the gripper
    assert obs["agent_pos"].shape == (7 + n_joints,) and obs["agent_pos"].dtype == np.float32
    assert env.action_space.shape == ((8,) if u.full_task else (7,)) and env.action_space.dtype == np.float32
    assert u.task == env_id.split("/")[1] and isinstance(u.task_description, str)
    assert u.metadata["render_fps"] == 10
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    for k in ("grains", "outcome", "is_success", "sim_fault", "T_world_bottle", "T_world_cup", "camera"):
        assert k in info, k
    assert info["T_world_bottle"].shape == (4, 4)
    cam = u.camera_info()
    assert cam["K"].shape == (3, 3) and cam["T_world_cam"].shape == (4, 4) and cam["distortion"].shape == (5,)
    assert info["grains"]["in_bottle"] == 8 and info["outcome"] == "none" and not info["is_success"]
    obs, r, term, trunc, info = env.step(u.hold_action())
    assert obs in space
    env.close()


def test_seeding_is_deterministic():
    env = gym.make("gym_pour/PourHuman-v0", n_grains=8)
    o1, i1 = env.reset(seed=7)
    o2, i2 = env.reset(seed=7)
    o3, i3 = env.reset(seed=8)
    np.testing.assert_array_equal(o1["particles.cup"], o2["particles.cup"])
    assert i1["phase_boundaries"] == i2["phase_boundaries"]
    assert i1["demo_params"]["pour_rad"] != i3["demo_params"]["pour_rad"]
    env.close()


@pytest.fixture(scope="module")
def franka():
    env = gym.make("gym_pour/PourFranka-v0", n_grains=4, obs_every=0)
    env.reset(seed=0)
    yield env
    env.close()


@pytest.mark.parametrize("bad, match", [
    (np.zeros(6, np.float32), "shape"),
    (np.zeros((1, 7), np.float32), "shape"),
    (np.array([0.3, 0, 0.1, np.nan, 0, 0, 0], np.float32), "finite"),
    (np.array([0.3, 0, 0.1, 0, 0, 0, 0], np.float32), "norm"),
])
def test_bad_actions_raise_one_error_type(franka, bad, match):
    with pytest.raises(PourEnvError, match=match):
        franka.step(bad)


def test_non_unit_quaternion_normalised_or_strict():
    env = gym.make("gym_pour/PourFranka-v0", n_grains=4, obs_every=0)
    env.reset(seed=0)
    a = env.unwrapped.bottle_pose()
    a[3:] *= 1.5
    env.step(a)  # normalised (documented)
    env.close()
    env = gym.make("gym_pour/PourFranka-v0", n_grains=4, obs_every=0, strict_quaternion=True)
    env.reset(seed=0)
    with pytest.raises(PourEnvError, match="unit quaternion"):
        env.step(a)
    env.close()


@pytest.mark.parametrize("options, match", [
    ({"cup": "blue"}, "white"), ({"bottle": "jar"}, "tall"), ({"configuration": "A1->A2"}, "A1->B1"),
    ({"configuration": 99}, "A1->B1"), ({"n_grains": 0}, "n_grains"), ({"colour": 1}, "valid"),
])
def test_bad_options_raise_with_valid_values(options, match):
    env = gym.make("gym_pour/PourHuman-v0", n_grains=4)
    with pytest.raises(PourEnvError, match=match):
        env.reset(seed=0, options=options)
    env.close()
    with pytest.raises(PourEnvError):
        gym.make("gym_pour/PourHuman-v0", **{k: v for k, v in options.items() if k != "colour"} or {"cup": "x"})


def test_variants_and_configuration_by_index():
    env = gym.make("gym_pour/PourHuman-v0", n_grains=6)
    for cup in gym_pour.CUP_VARIANTS:
        _, info = env.reset(seed=0, options={"cup": cup, "bottle": "tall", "configuration": 5})
        assert info["configuration"] == gym_pour.configuration_names()[5]
        assert info["grains"]["in_bottle"] == 6
    env.close()


def test_human_demo_phases_ordered_and_bottle_tilts_past_90_degrees():
    env = gym.make("gym_pour/PourHuman-v0", n_grains=20, obs_every=0)
    obs, info = env.reset(seed=4, options={"configuration": "C2->A1"})
    pb = info["phase_boundaries"]
    assert list(pb) == ["pick", "pour", "place"]
    assert pb["pick"][0] == 0 and pb["pick"][1] == pb["pour"][0] < pb["pour"][1] == pb["place"][0] < pb["place"][1]
    phases, tilts, steps = [], [], 0
    start = info["T_world_bottle"][:3, 3].copy()
    while True:
        obs, r, term, trunc, info = env.step(env.action_space.sample())  # the action is ignored
        phases.append(info["phase"])
        tilts.append(math.degrees(tilt_angle(info["T_world_bottle"][:3, :3])))
        steps += 1
        if term or trunc:
            break
    assert term and not trunc and steps >= pb["place"][1] - 1
    order = [p for i, p in enumerate(phases) if i == 0 or phases[i - 1] != p]
    assert order == ["pick", "pour", "place"]
    tilts = np.array(tilts)
    ph = np.array(phases)
    assert tilts[ph == "pour"].max() > 90 and tilts[ph == "pick"].max() < 20
    assert tilts[-1] < 10  # placed upright again
    end = info["T_world_bottle"][:3, 3]
    assert np.linalg.norm(end[:2] - start[:2]) < 0.06 and end[2] < 0.01
    assert info["grains"]["in_cup"] >= 14 and info["grains"]["in_bottle"] == 0  # 60-grain demos: test_slow
    assert info["outcome"] == gym_pour.grading.outcome(info["grains"])
    assert info["settled"] and info["is_success"] == (info["outcome"] in ("perfect", "near"))
    env.close()


def test_human_motion_differs_from_oracle_motion():
    """Human demonstrations tilt while travelling; the oracle transports upright."""
    from gym_pour import scene
    from gym_pour.human import plan_human_demo
    rng = np.random.default_rng(0)
    demo = plan_human_demo([0.32, 0.2, 0.0], [0.52, -0.2, 0.0], scene.bottle_spec("original"),
                           scene.cup_spec("original"), rng)
    R = [tilt_angle(gym_pour.transforms.quat_to_mat(q)) for q in demo.quats_wxyz[::50]]
    z = demo.positions_m[::50, 2]
    moving_and_tilted = [(t > math.radians(20)) and zz > 0.05 for t, zz in zip(R, z)]
    assert any(moving_and_tilted)


def test_grains_through_a_wall_are_a_sim_fault_not_a_grade():
    env = gym.make("gym_pour/PourHuman-v0", n_grains=4, obs_every=0)
    env.reset(seed=0)
    u = env.unwrapped
    T = u.info_T_world_bottle()
    inside = np.array([T[:3, 3] + [0.0, 0.0, 0.02 + 0.011 * i] for i in range(4)])
    u.set_grain_positions(inside)
    obs, r, term, trunc, info = env.step(u.bottle_pose())
    assert info["sim_fault"] == "" and info["grains"]["in_bottle"] == 4
    pts = u.grain_positions()
    pts[0] = T[:3, 3] + [0.0, u.bottle_spec.body_outer_radius_m + 0.012, 0.03]
    u.set_grain_positions(pts, reset_fault_monitor=False)
    obs, r, term, trunc, info = env.step(u.bottle_pose())
    assert term and info["sim_fault"].startswith("grain_through_bottle_wall")
    assert info["outcome"] == "sim_fault" and not info["is_success"] and info["grains"]["in_cup"] == -1
    env.close()


def test_teleported_grains_are_graded_in_the_env():
    env = gym.make("gym_pour/PourHuman-v0", n_grains=20, obs_every=0)
    env.reset(seed=0, options={"configuration": "A1->C1"})
    u = env.unwrapped
    c = u.T_world_cup[:3, 3]
    g = np.array([c + [0.02 * math.cos(i), 0.02 * math.sin(i), 0.012 + 0.011 * (i // 6)] for i in range(20)])
    u.set_grain_positions(g)
    assert u.grade()["in_cup"] == 20
    g[:3] = [0.75, 0.0, 0.006]  # three on the table: 15 % spilled
    u.set_grain_positions(g)
    counts = u.grade()
    assert (counts["in_cup"], counts["spilled"]) == (17, 3)
    assert gym_pour.grading.outcome(counts) == "fail"
    env.close()


def test_unknown_action_frame_lists_the_valid_ones():
    env = gym.make("gym_pour/PourHuman-v0", n_grains=4, action_frame="world")
    env.close()
    with pytest.raises(PourEnvError, match="'world'.*'relative'"):
        gym.make("gym_pour/PourHuman-v0", action_frame="cup")


def test_relative_action_frame_moves_the_bottle_by_the_displacement():
    env = gym.make("gym_pour/PourFranka-v0", action_frame="relative", obs_every=0, n_grains=10,
                   configuration="A2->C2")
    obs, info = env.reset(seed=0)
    T0 = info["T_world_bottle"]
    lift = np.array([0.0, 0.0, 0.05, 1.0, 0.0, 0.0, 0.0], dtype=np.float32)
    for _ in range(8):
        obs, _, _, _, info = env.step(lift)
    assert not info["infeasible"]
    np.testing.assert_allclose(info["T_world_bottle"][:3, 3], T0[:3, 3] + [0, 0, 0.05], atol=0.01)
    assert env.action_space.contains(lift)
    env.close()
