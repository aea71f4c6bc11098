"""Every constructor argument and reset option of PourEnv rejects bad values up front, with one
PourEnvError (one line) naming the argument, the value, what is valid and the fix; stepping
after termination is an error too."""

import math
import re

import gymnasium as gym
import numpy as np
import pytest

import gym_pour
from gym_pour import PourEnvError, scene
from gym_pour.env import PourEnv

# (argument, bad value, a regex the message must match beyond the argument's name)
BAD_KWARGS = [
    ("robot", "ur5", "valid"), ("robot", 3, "valid"), ("robot", True, "valid"),
    ("protocol", "grasp", "'full'"), ("protocol", None, "'lifted'"),
    ("cup", "mug", "white"), ("cup", 3, "white"), ("cup", ["white"], "white"), ("cup", None, "white"),
    ("bottle", "jar", "tall"), ("bottle", 1.0, "tall"),
    ("configuration", "A1->A2", "A1->B1"), ("configuration", 24, "0..23"), ("configuration", -1, "0..23"),
    ("configuration", True, "A1->B1"), ("configuration", 2.5, "A1->B1"), ("configuration", None, "A1->B1"),
    ("n_grains", 0, "1..189"), ("n_grains", -3, "1..189"), ("n_grains", True, r"\(bool\)"), ("n_grains", 2.5, "int"),
    ("n_grains", "60", "int"), ("n_grains", 190, "'original' 189, 'tall' 153"), ("n_grains", None, "int"),
    ("n_particles", 0, "1..100000"), ("n_particles", -1, "int"), ("n_particles", True, r"\(bool\)"),
    ("n_particles", 64.0, "int"), ("n_particles", "64", "int"), ("n_particles", 100_001, "1..100000"),
    ("control_hz", 0, "whole number"), ("control_hz", -10, "whole number"), ("control_hz", 7, "whole number"),
    ("control_hz", 500, "k = 2..500"), ("control_hz", 0.5, "k = 2..500"), ("control_hz", True, r"\(bool\)"),
    ("control_hz", "10", "whole number"), ("control_hz", math.nan, "whole number"), ("control_hz", math.inf, "Hz"),
    ("image_size", (0, 0), "8..2048"), ("image_size", (120,), "height, width"), ("image_size", (120, 160, 3), "two ints"),
    ("image_size", (7, 160), "8..2048"), ("image_size", (120.0, 160.0), "ints"), ("image_size", (True, 160), "ints"),
    ("image_size", "120x160", "ints"), ("image_size", 120, "ints"), ("image_size", (3000, 160), "8..2048"),
    ("render_size", (0, 0), "8..2048"), ("render_size", (240,), "height, width"), ("render_size", None, "ints"),
    ("depth_noise_std", -0.001, r"\[0.0, 0.05\]"), ("depth_noise_std", 0.06, r"\[0.0, 0.05\]"),
    ("depth_noise_std", True, r"\(bool\)"), ("depth_noise_std", "0.002", "number"),
    ("depth_noise_std", math.nan, "number"), ("depth_noise_std", None, "number"),
    ("depth_dropout", -0.1, r"\[0.0, 1.0\)"), ("depth_dropout", 1.0, r"\[0.0, 1.0\)"), ("depth_dropout", 1.5, "fraction"),
    ("depth_dropout", True, r"\(bool\)"),
    ("obs_every", -1, ">= 0"), ("obs_every", 1.5, "int"), ("obs_every", True, r"\(bool\)"), ("obs_every", "1", "int"),
    ("position_jitter_m", 5, r"\[0.0, 0.1\]"), ("position_jitter_m", -0.001, "anywhere between them"),
    ("position_jitter_m", 0.101, r"\[0.0, 0.1\]"), ("position_jitter_m", True, r"\(bool\)"),
    ("position_jitter_m", math.inf, "number"),
    ("start_lift_m", -1, r"\[0.0, 0.3\]"), ("start_lift_m", 0.31, r"\[0.0, 0.3\]"), ("start_lift_m", True, r"\(bool\)"),
    ("start_lift_m", "0.09", "number"),
    ("strict_quaternion", 1, "True or False"), ("strict_quaternion", 0, "True or False"),
    ("strict_quaternion", "yes", "True or False"), ("strict_quaternion", None, "True or False"),
    ("privileged_state", 1, "True or False"), ("privileged_state", "yes", "True or False"),
    ("privileged_state", None, "True or False"),
    ("render_mode", "human", "rgb_array"), ("render_mode", 1, "rgb_array"),
    ("action_frame", "joint", "relative"), ("action_frame", 1, "relative"), ("action_frame", None, "relative"),
    ("action_frame", ["world"], "relative"),
    ("appearance", "neon", "table_dark"), ("appearance", 0, "table_dark"),
    ("extra_cameras", "side", "bare string"), ("extra_cameras", ("x",), "side"), ("extra_cameras", (3,), "Camera"),
    ("extra_cameras", ("side", "side"), "unique"), ("extra_cameras", 3, "tuple"),
    ("pixels_cameras", "front", "bare string"), ("pixels_cameras", ("front", "front"), "unique"),
    ("pixels_cameras", ("wrist",), "front"), ("pixels_cameras", 5, "tuple"),
    # the perturbations as every episode's defaults (their full checks: BAD_PERTURBATIONS)
    ("cup_shift", {"offset_m": (0.5, 0.0), "at": 3}, "at most 0.15 m"), ("cup_shift", (0.05, 0.0), "must be a dict"),
    ("grasp_slip", {"offset_m": (0.0, 0.0, 0.1), "rotation_deg": (0, 0, 0), "at": 3}, "at most 0.05 m"),
    ("first_frame_noise", -1.0, r"\[0, 100\]"),
    # the amount asked: the fill level, the share poured, the cup camera
    ("fill", 0.05, "fill=0.05"), ("fill", 1.5, "fill=1.5"), ("fill", "half", "fill='half'"),
    ("pour_amount", 1.5, "pour_amount=1.5"), ("pour_amount", 0.0, "pour_amount=0.0"),
    ("cup_depth", 1, "True or False"), ("cup_depth", "yes", "True or False"),
    ("scene_cloud", 1, "True or False"), ("placement", "anywhere", "'table_held_out'"), ("placement", None, "'grid'"),
    ("obstacle", "wall", "'shelf'"), ("obstacle", 3, "'box'"),
]

# messages name the argument (the errors of the other modules say "unknown robot ..." etc.)
NAMED_AS = {"robot": "robot", "configuration": "configuration", "render_mode": "render_mode",
            "action_frame": "action_frame", "extra_cameras": "camera"}


def _check_message(err, name, pattern):
    msg = str(err)
    assert NAMED_AS.get(name, name) in msg, msg
    assert "\n" not in msg
    assert re.search(pattern, msg), (pattern, msg)


@pytest.mark.parametrize("name, value, pattern", BAD_KWARGS, ids=[f"{n}={v!r}" for n, v, _ in BAD_KWARGS])
def test_bad_constructor_argument_raises_naming_it(name, value, pattern):
    robot = "franka" if name != "robot" else value
    kwargs = {} if name == "robot" else {name: value}
    with pytest.raises(PourEnvError) as exc:
        PourEnv(robot=robot, **kwargs)
    _check_message(exc.value, name, pattern)


def test_every_constructor_argument_is_covered():
    import inspect

    args = set(inspect.signature(PourEnv.__init__).parameters) - {"self"}
    assert args == {n for n, _, _ in BAD_KWARGS}, args ^ {n for n, _, _ in BAD_KWARGS}


def test_grains_must_fit_the_bottle_up_front():
    for bottle, cap in (("original", 189), ("tall", 153)):
        spec = scene.bottle_spec(bottle)
        assert scene.grain_capacity(spec) == cap
        assert scene.grain_start_positions_bottle(spec, cap, np.random.default_rng(0)).shape == (cap, 3)
        with pytest.raises(PourEnvError, match=f"at most {cap}"):
            scene.grain_start_positions_bottle(spec, cap + 1, np.random.default_rng(0))
    PourEnv(robot="franka", bottle="tall", n_grains=153)
    with pytest.raises(PourEnvError, match=r"n_grains=154 .*'tall' bottle"):
        PourEnv(robot="franka", bottle="tall", n_grains=154)


BAD_OPTIONS = [(n, v, p) for n, v, p in BAD_KWARGS if n in (
    "cup", "bottle", "configuration", "n_grains", "depth_noise_std", "depth_dropout", "position_jitter_m",
    "start_lift_m", "appearance")]


CS, GS = "cup_shift", "grasp_slip"
BAD_PERTURBATIONS = [
    (CS, (0.05, 0.0), "must be a dict"), (CS, {"offset_m": (0.05, 0.0)}, r"missing \['at'\]"),
    (CS, {"offset_m": (0.05, 0.0), "at": 3, "speed": 1}, r"unknown \['speed'\]"),
    (CS, {"offset_m": 0.05, "at": 3}, "2 or 3 finite numbers"), (CS, {"offset_m": (0.05,), "at": 3}, "2 or 3"),
    (CS, {"offset_m": (0.05, math.nan), "at": 3}, "finite"), (CS, {"offset_m": (True, 0.0), "at": 3}, "finite numbers"),
    (CS, {"offset_m": (0.05, 0.0, 0.01), "at": 3}, "z offset must be 0"),
    (CS, {"offset_m": (0.12, 0.12), "at": 3}, "at most 0.15 m"),
    (CS, {"offset_m": (0.05, 0.0), "at": -1}, "step index"), (CS, {"offset_m": (0.05, 0.0), "at": 2.0}, "step index"),
    (CS, {"offset_m": (0.05, 0.0), "at": True}, "step index"), (CS, {"offset_m": (0.05, 0.0), "at": "pour"}, "tilt_onset"),
    (CS, {"offset_m": (0.05, 0.0), "at": 3, "duration_s": 0}, r"\[0.002, 2.0\]"),
    (CS, {"offset_m": (0.05, 0.0), "at": 3, "duration_s": 5.0}, r"\[0.002, 2.0\]"),
    (CS, {"offset_m": (0.05, 0.0), "at": "tilt_onset", "tilt_deg": 90}, r"\(0, 90\)"),
    (CS, {"offset_m": (0.05, 0.0), "at": 3, "tilt_deg": 20}, "at='tilt_onset' only"),
    (GS, [("at", 3)], "must be a dict"), (GS, {"offset_m": (0, 0, -0.02)}, r"missing \['at'\]"),
    (GS, {"at": 3, "offset_m": (0.0, -0.02)}, "3 finite numbers"), (GS, {"at": 3, "offset_m": (0, 0, 0.06)}, "at most 0.05 m"),
    (GS, {"at": 3, "rotation_deg": 10}, "3 finite numbers"), (GS, {"at": 3, "rotation_deg": (0, 50, 0)}, "at most 45 deg"),
    (GS, {"at": "now"}, "step index"), (GS, {"at": 3, "slip": 1}, r"unknown \['slip'\]"),
    ("first_frame_noise", -1.0, r"\[0, 100\]"), ("first_frame_noise", 101, r"\[0, 100\]"),
    ("first_frame_noise", True, r"\[0, 100\]"), ("first_frame_noise", "5", r"\[0, 100\]"),
    ("first_frame_noise", 30.0, "exceeds 0.05 m"),
]


@pytest.fixture(scope="module")
def franka():
    env = gym.make("gym_pour/PourFranka-v0", n_grains=4, obs_every=0, image_size=(32, 32))
    yield env
    env.close()


@pytest.mark.parametrize("name, value, pattern", BAD_PERTURBATIONS, ids=[f"{n}={v!r}" for n, v, _ in BAD_PERTURBATIONS])
def test_bad_perturbation_option_raises_naming_it(franka, name, value, pattern):
    with pytest.raises(PourEnvError) as exc:
        franka.reset(seed=0, options={name: value})
    _check_message(exc.value, name, pattern)


@pytest.fixture(scope="module")
def human():
    env = gym.make("gym_pour/PourHuman-v0", n_grains=4, obs_every=0, image_size=(32, 32))
    yield env
    env.close()


@pytest.mark.parametrize("name, value, pattern", BAD_OPTIONS, ids=[f"{n}={v!r}" for n, v, _ in BAD_OPTIONS])
def test_bad_reset_option_raises_naming_it(human, name, value, pattern):
    with pytest.raises(PourEnvError) as exc:
        human.reset(seed=0, options={name: value})
    _check_message(exc.value, name, pattern)


def test_reset_option_combinations_unknown_keys_and_recovery(human):
    with pytest.raises(PourEnvError, match=r"n_grains=160 .*'tall' bottle"):
        human.reset(seed=0, options={"bottle": "tall", "n_grains": 160})
    with pytest.raises(PourEnvError, match=r"unknown reset option\(s\) \['colour'\]"):
        human.reset(seed=0, options={"colour": "red"})
    with pytest.raises(PourEnvError, match="must be a dict"):
        human.reset(seed=0, options=[("cup", "white")])
    # a rejected reset leaves the env usable
    obs, info = human.reset(seed=0, options={"cup": "white", "n_grains": np.int64(4), "position_jitter_m": 0})
    assert info["grains"]["total"] == 4 and human.unwrapped.options["position_jitter_m"] == 0.0


def test_valid_edge_values_are_accepted():
    env = PourEnv(robot="kinova", control_hz=250, image_size=[8, 2048], n_particles=1, obs_every=0,
                  position_jitter_m=0.03, depth_dropout=0.99, depth_noise_std=0.05, strict_quaternion=np.bool_(True))
    assert env.n_substeps == 2 and env.camera.width == 2048
    assert PourEnv(control_hz=1).n_substeps == 500 and PourEnv(control_hz=2.5).n_substeps == 200


def test_step_after_termination_is_an_error():
    env = gym.make("gym_pour/PourHuman-v0", n_grains=4, obs_every=0, image_size=(32, 32))
    env.reset(seed=0)
    u = env.unwrapped
    T = u.info_T_world_bottle()
    u.set_grain_positions(np.array([T[:3, 3] + [0.0, 0.0, 0.02 + 0.011 * i] for i in range(4)]))
    env.step(u.bottle_pose())
    pts = u.grain_positions()
    pts[0] = T[:3, 3] + [0.0, u.bottle_spec.body_outer_radius_m + 0.012, 0.03]  # through the wall
    u.set_grain_positions(pts, reset_fault_monitor=False)
    obs, r, term, trunc, info = env.step(u.bottle_pose())
    assert term and info["sim_fault"]
    with pytest.raises(PourEnvError, match=r"terminated at step 2 \(sim_fault grain_through_bottle_wall:0\); "
                                           r"call reset\(\)"):
        env.step(u.bottle_pose())
    env.reset(seed=0)
    env.step(u.bottle_pose())  # a new episode steps again
    env.close()
    assert gym_pour.PourEnvError is PourEnvError
