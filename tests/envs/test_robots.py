"""Arms from the makers' DH tables: MJCF forward kinematics, limits, contacts, OSC tracking."""

import math

import mujoco
import numpy as np
import pytest

from gym_pour import robots
from gym_pour.env import PourEnv
from gym_pour.transforms import rotation_angle_between

PI = math.pi


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _tr(x, y, z):
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def panda_flange(q):
    """Franka's published modified-DH table (a, d, alpha), written out independently."""
    table = [(0, 0.333, 0), (0, 0, -PI / 2), (0, 0.316, PI / 2), (0.0825, 0, PI / 2),
             (-0.0825, 0.384, -PI / 2), (0, 0, PI / 2), (0.088, 0, PI / 2)]
    T = np.eye(4)
    for (a, d, al), qi in zip(table, q):
        T = T @ _rx(al) @ _tr(a, 0, 0) @ _rz(qi) @ _tr(0, 0, d)
    return T @ _tr(0, 0, 0.107)


# the Kinova's base stands 0.15 m, the UR5e's 0.30 m behind the world origin (their descriptions' "Mounting")
MOUNT_BEHIND_M = (-0.15, 0.0, 0.0)
UR5E_MOUNT_M = (-0.30, 0.0, 0.0)


def gen3_tool(q):
    """Kinova Gen3 user guide classic DH (alpha, a, d, theta), base -> frame 0 = Rx(pi), in the
    world frame (the base at MOUNT_BEHIND_M)."""
    d = [-0.2848, -0.0118, -0.4208, -0.0128, -0.3143, 0.0, -0.1674]
    al = [PI / 2] * 6 + [PI]
    off = [0] + [PI] * 6
    T = _tr(*MOUNT_BEHIND_M) @ _rx(PI)
    for i in range(7):
        T = T @ _rz(q[i] + off[i]) @ _tr(0, 0, d[i]) @ _rx(al[i])
    return T


def ur5e_flange(q):
    """UR's published UR5e classic DH table (a, d, alpha), written out independently; the arm
    is mounted 0.30 m behind the world origin (UR5E_MOUNT_M)."""
    a = [0, -0.425, -0.3922, 0, 0, 0]
    d = [0.1625, 0, 0, 0.1333, 0.0997, 0.0996]
    al = [PI / 2, 0, 0, PI / 2, -PI / 2, 0]
    T = _tr(*UR5E_MOUNT_M)
    for i in range(6):
        T = T @ _rz(q[i]) @ _tr(0, 0, d[i]) @ _tr(a[i], 0, 0) @ _rx(al[i])
    return T


# Franka FCI "Limits for Panda"; Kinova Gen3 user guide (joints 1, 3, 5, 7 continuous);
# UR5e: ros-industrial ur_description (+-2 pi, the elbow +-pi)
PUBLISHED_JOINT_LIMITS_RAD = {
    "franka": [(-2.8973, 2.8973), (-1.7628, 1.7628), (-2.8973, 2.8973), (-3.0718, -0.0698), (-2.8973, 2.8973),
               (-0.0175, 3.7525), (-2.8973, 2.8973)],
    "kinova": [None, (-2.2497, 2.2497), None, (-2.5796, 2.5796), None, (-2.0996, 2.0996), None],
    "ur5e": [(-2 * PI, 2 * PI), (-2 * PI, 2 * PI), (-PI, PI), (-2 * PI, 2 * PI), (-2 * PI, 2 * PI), (-2 * PI, 2 * PI)],
}
PUBLISHED_TORQUE_LIMITS_NM = {"franka": [87, 87, 87, 87, 12, 12, 12], "kinova": [39, 39, 39, 39, 9, 9, 9],
                              "ur5e": [150, 150, 150, 28, 28, 28]}
ARMS = ["franka", "kinova", "ur5e"]


@pytest.mark.parametrize("name", ARMS)
def test_mjcf_matches_dh_table(name):
    env = PourEnv(robot=name, n_grains=1)
    m, d = env.model if hasattr(env, "model") else None, None
    env.reset(seed=0, options={"configuration": "A2->C2"})
    m, d = env.model, mujoco.MjData(env.model)
    spec = robots.ROBOTS[name]
    ref = {"franka": panda_flange, "kinova": gen3_tool, "ur5e": ur5e_flange}[name]
    rng = np.random.default_rng(0)
    flange = m.body("flange").id
    for _ in range(50):
        q = rng.uniform(-PI, PI, spec.n_joints)
        d.qpos[:spec.n_joints] = q
        mujoco.mj_kinematics(m, d)
        T = ref(q)
        np.testing.assert_allclose(d.xpos[flange], T[:3, 3], atol=1e-6)
        np.testing.assert_allclose(d.xmat[flange].reshape(3, 3), T[:3, :3], atol=1e-6)
    # the makers' joint limits, continuous joints unlimited
    for i, lim in enumerate(PUBLISHED_JOINT_LIMITS_RAD[name]):
        j = m.joint(f"joint{i + 1}")
        if lim is None:
            assert not m.jnt_limited[j.id]
        else:
            assert m.jnt_limited[j.id] and np.allclose(m.jnt_range[j.id], lim)
    np.testing.assert_allclose(m.actuator_ctrlrange[:, 1], PUBLISHED_TORQUE_LIMITS_NM[name])
    np.testing.assert_allclose(spec.torque_limits_nm, PUBLISHED_TORQUE_LIMITS_NM[name])
    env.close()


@pytest.mark.parametrize("name", ARMS)
def test_arm_self_contacts_excluded(name):
    env = PourEnv(robot=name, n_grains=1)
    env.reset(seed=0, options={"configuration": "A2->C2"})
    m = env.model
    arm = [g for g in range(m.ngeom) if env._geom_label[g] == 5]
    for a in arm:
        for b in arm:
            ok = (m.geom_contype[a] & m.geom_conaffinity[b]) or (m.geom_contype[b] & m.geom_conaffinity[a])
            assert not ok
    env.close()


@pytest.mark.parametrize("name", ARMS)
def test_osc_tracks_short_waypoint_path(name):
    env = PourEnv(robot=name, n_grains=5, obs_every=0)
    env.reset(seed=0, options={"configuration": "B2->C2"})
    start = env.bottle_pose().astype(float)
    errs = []
    n = 20
    for k in range(1, n + 25):
        s = min(k / n, 1.0)
        s = s * s * (3 - 2 * s)
        target = start.copy()
        target[:3] += s * np.array([0.06, -0.06, 0.12])
        _, _, _, _, info = env.step(target.astype(np.float32))
        errs.append(np.linalg.norm(info["T_world_bottle"][:3, 3] - target[:3]))
    assert info["infeasible"] == "" and info["sim_fault"] == ""
    assert max(errs) < 0.006, max(errs)
    assert errs[-1] < 0.001, errs[-1]
    R_target = np.eye(3)
    assert rotation_angle_between(info["T_world_bottle"][:3, :3], R_target) < math.radians(0.5)
    env.close()


def test_unreachable_start_is_reported():
    env = PourEnv(robot="kinova", n_grains=1, obs_every=0)
    # B1 lifted 9 cm: too close to the base
    _, info = env.reset(seed=0, options={"configuration": "B1->A1", "start_lift_m": 0.09})
    assert info["infeasible"] == "start_pose_unreachable" and not info["feasible"]
    env.close()


def test_far_target_is_reported_not_hidden():
    env = PourEnv(robot="franka", n_grains=1, obs_every=0)
    env.reset(seed=0, options={"configuration": "A2->C2"})
    a = env.bottle_pose()
    a[:3] = [1.05, 0.0, 0.9]  # inside the action box, far beyond the arm's reach
    _, _, _, _, info = env.step(a)
    assert info["infeasible"] == "reach" and info["infeasible_step"] == 0
    b = env.bottle_pose()
    b[2] = 5.0  # outside the action box: clipped and reported
    env.reset(seed=0)
    _, _, _, _, info = env.step(b)
    assert info["infeasible"] == "out_of_workspace"
    env.close()


def test_the_start_posture_takes_the_winding_with_room_both_ways():
    from gym_pour.drivers import nearest_winding

    limits = robots.limits_array(robots.ROBOTS["ur5e"])  # +-2 pi, the elbow +-pi
    q = np.radians([-315.0, 250.0, -120.0, 240.0, 359.0, -90.0])
    w = nearest_winding(q, limits)
    np.testing.assert_allclose(np.degrees(w), [45.0, -110.0, -120.0, -120.0, -1.0, -90.0], atol=1e-9)
    assert np.all((w >= limits[:, 0]) & (w <= limits[:, 1]))
    # whole turns only: every joint's pose is the same
    np.testing.assert_allclose(np.cos(w), np.cos(q), atol=1e-12)
    np.testing.assert_allclose(np.sin(w), np.sin(q), atol=1e-12)
    # narrower ranges (the Franka's) and continuous joints (the Kinova's) are kept as they are
    for arm in ("franka", "kinova"):
        lim = robots.limits_array(robots.ROBOTS[arm])
        q = np.clip(np.full(len(lim), 2.5), lim[:, 0], lim[:, 1])
        np.testing.assert_array_equal(nearest_winding(q, lim), q)
    # the UR5e starts every grid configuration with its base joint near the middle of its range
    env = PourEnv(robot="ur5e", n_grains=4)
    for name in ("A1->C2", "C2->A1"):
        env.reset(seed=0, options={"configuration": name})
        assert abs(env.data.qpos[0]) < math.pi
