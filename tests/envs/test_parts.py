"""The parts of PourEnv on their own: tasks and reset options, cameras, drivers, the
feasibility helpers and the rotation helpers (no physics)."""

import math

import gymnasium as gym
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import gym_pour
from gym_pour import PourEnvError, feasibility, tasks, transforms
from gym_pour.cameras import EXTRA_CAMERAS, Camera, CameraRig
from gym_pour.control import min_jerk, min_jerk_pose_path
from gym_pour.drivers import ArmDriver, HumanDriver, make_driver


def test_task_table_is_what_gymnasium_registered():
    assert tuple(t.env_id for t in tasks.TASKS) == gym_pour.ENV_IDS
    for t in tasks.TASKS:
        spec = gym.spec(t.env_id)
        protocol = {} if t.protocol == "lifted" else {"protocol": t.protocol}
        assert spec.max_episode_steps == t.max_episode_steps and spec.kwargs == {"robot": t.robot, **protocol}
    assert gym.spec("gym_pour/PourFranka-v0").max_episode_steps == gym_pour.DEFAULT_EPISODE_STEPS == 150
    assert tasks.task_for("kinova").name == "PourKinova-v0" and tasks.task_for(None).name == "PourHuman-v0"
    assert tasks.task_for("ur5e", "full").name == "PourUR5eFull-v0"
    assert gym.spec("gym_pour/PourFrankaFull-v0").max_episode_steps == tasks.FULL_EPISODE_STEPS
    with pytest.raises(PourEnvError, match="unknown robot 'ur5'"):
        tasks.task_for("ur5")


def test_reset_options_merge_ignores_lerobot_keys_and_rejects_unknown_ones():
    defaults = dict(cup="original", bottle="original", configuration="A1->C1", n_grains=10, depth_noise_std=0.0,
                    depth_dropout=0.0, position_jitter_m=0.0, start_lift_m=0.0, appearance="default")
    opts = tasks.merge_options(defaults, {"lerobot_new_rollout": True, "n_grains": np.int64(7), "cup": "white"})
    assert opts["n_grains"] == 7 and type(opts["n_grains"]) is int and opts["cup"] == "white"
    assert defaults["cup"] == "original"  # the defaults are not changed
    with pytest.raises(PourEnvError, match="unknown reset option"):
        tasks.merge_options(defaults, {"colour": "red"})
    with pytest.raises(PourEnvError, match="start_lift_m"):
        tasks.merge_options(defaults, {"start_lift_m": 0.5})


def test_camera_rig_names_sizes_and_errors():
    rig = CameraRig(Camera(width=80, height=60), ["side"], render_size=(50, 70))
    assert [c.name for c in rig.all] == ["front", "side"] and rig.get("side") is EXTRA_CAMERAS["side"]
    assert rig.offscreen() == (96, 96)  # the side camera is the largest
    assert rig.mjcf().count("<camera") == 2
    with pytest.raises(PourEnvError, match="unknown camera 'top'"):
        rig.get("top")
    with pytest.raises(PourEnvError, match="unique"):
        CameraRig(Camera(), ["side", "side"])
    with pytest.raises(PourEnvError, match="unknown extra camera"):
        CameraRig(Camera(), ["top"])


def test_drivers_by_agent():
    assert isinstance(make_driver(None, 10.0, 50), HumanDriver) and make_driver(None, 10.0, 50).spec is None
    arm = make_driver("franka", 10.0, 50)
    assert isinstance(arm, ArmDriver) and arm.spec.name == "franka"
    with pytest.raises(PourEnvError, match="start_lift_m"):
        HumanDriver(10.0).check_start_lift(0.09)
    arm.check_start_lift(0.09)


def test_joint_limit_helpers():
    limits = np.array([[-1.0, 1.0], [-np.inf, np.inf], [0.0, 2.0]])
    q = np.array([0.9995, 123.0, 1.0])
    near = feasibility.joints_near_limit(q, limits, 1e-3)
    assert near.tolist() == [True, False, False]  # a continuous joint is never near a limit
    assert feasibility.joint_limit_reason(near) == "joint_limit:joint1"
    assert feasibility.joint_limit_reason(np.zeros(3, bool)) == ""
    assert feasibility.limit_margin_rad(q, limits) == pytest.approx(0.0005)
    assert feasibility.limit_margin_rad(q[1:2], limits[1:2]) == 10.0
    assert math.radians(1.0) == feasibility.JOINT_AT_LIMIT_RAD


def test_rotation_helpers_agree_with_scipy():
    for a in (-2.0, 0.3, 1.7):
        np.testing.assert_allclose(transforms.rot_x_cossin(a), Rotation.from_euler("x", a).as_matrix(), atol=1e-15)
        np.testing.assert_allclose(transforms.rot_z_cossin(a), transforms.rot_z(a), atol=1e-15)
        q = transforms.quat_zy(a, 0.4)
        R = Rotation.from_euler("z", a).as_matrix() @ Rotation.from_euler("y", 0.4).as_matrix()
        np.testing.assert_allclose(transforms.quat_to_mat(q), R, atol=1e-12)
        np.testing.assert_allclose(transforms.quat_to_mat(transforms.quat_z(a)), transforms.rot_z(a), atol=1e-12)
    axis = np.array([0.0, 1.0, 0.0])
    many = transforms.tilt_after_yaw(axis, np.array([0.2, 0.5]), np.array([0.1, -0.3]))
    one = transforms.tilt_after_yaw(axis, 0.5, -0.3)
    np.testing.assert_array_equal(many[1].as_matrix(), one.as_matrix())
    assert transforms.yaw_between([1, 0], [0, 1]) == pytest.approx(math.pi / 2)
    T = transforms.look_at_T((1.0, 0.0, 1.0), (0.0, 0.0, 0.0))
    np.testing.assert_allclose(T[:3, 2], np.array([-1.0, 0.0, -1.0]) / math.sqrt(2), atol=1e-15)


def test_min_jerk_timing():
    s = min_jerk(np.array([-0.5, 0.0, 0.5, 1.0, 2.0]))
    np.testing.assert_allclose(s, [0.0, 0.0, 0.5, 1.0, 1.0], atol=1e-15)


def test_oracle_path_uses_the_one_min_jerk_formula():
    """The oracle's waypoint path is timed by control.min_jerk, bit for bit."""
    p0, p1 = np.array([0.1, -0.2, 0.3]), np.array([0.4, 0.25, 0.05])
    R0, R1 = np.eye(3), transforms.rot_axis([1.0, 2.0, 0.5], 1.3)
    ps, Rs = min_jerk_pose_path([(p0, R0), (p1, R1)], [0.77], 0.01)
    tau = np.arange(1, 78) / 77
    np.testing.assert_array_equal(ps[1:], p0[None] + min_jerk(tau)[:, None] * (p1 - p0)[None])
    np.testing.assert_array_equal(ps[0], p0)
    assert transforms.rotation_angle_between(Rs[-1], R1) < 1e-12
