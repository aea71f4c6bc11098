"""Planning-time arm kinematics against the env's MuJoCo arms and finite differences."""

import math

import mujoco
import numpy as np
import pytest

from gym_pour import robots
from lerobot_particle.geometry import GeometryError
from lerobot_particle.planning import (
    forward_kinematics,
    get_arm,
    tool_offset_from_observation,
    tool_pose_and_jacobian,
)


@pytest.mark.parametrize("name", ["franka", "kinova"])
def test_forward_kinematics_matches_the_env_dh_reference(name, rng):
    arm, spec = get_arm(name), robots.ROBOTS[name]
    q = rng.uniform(-2.0, 2.0, (6, 7))
    joints, flange = forward_kinematics(arm, q)
    for i in range(len(q)):
        ref = robots.dh_fk(spec, q[i])
        np.testing.assert_allclose(flange[i], ref[7], atol=1e-12)
        for k in range(7):
            np.testing.assert_allclose(joints[i, k], ref[k], atol=1e-12)


@pytest.mark.parametrize("name", ["franka", "kinova"])
def test_tool_pose_matches_the_mujoco_arm_tcp(name, rng):
    """The same tables drive gym_pour's MJCF: the planner's tool pose (with the tool offset
    it infers from one observation) is the simulated TCP at other joint angles too."""
    import gymnasium as gym

    env = gym.make(f"gym_pour/Pour{name.capitalize()}-v0", n_grains=1)
    env.reset(seed=0)
    u = env.unwrapped
    m, d = u.model, mujoco.MjData(u.model)
    arm = get_arm(name)
    q0 = np.array(robots.ROBOTS[name].home_rad)

    def mujoco_tcp(q):
        d.qpos[:7] = q
        mujoco.mj_kinematics(m, d)
        T = np.eye(4)
        T[:3, :3] = d.site_xmat[u._tcp_site].reshape(3, 3)
        T[:3, 3] = d.site_xpos[u._tcp_site]
        return T

    T_flange_tool = tool_offset_from_observation(arm, q0, mujoco_tcp(q0))
    q = q0 + rng.uniform(-0.3, 0.3, 7)
    tool, _ = tool_pose_and_jacobian(arm, q[None], T_flange_tool)
    np.testing.assert_allclose(tool[0], mujoco_tcp(q), atol=1e-6)
    env.close()


@pytest.mark.parametrize("name", ["franka", "kinova"])
def test_jacobian_matches_finite_differences(name, rng):
    arm = get_arm(name)
    q = rng.uniform(-1.5, 1.5, (1, 7))
    T_flange_tool = np.eye(4)
    T_flange_tool[:3, 3] = (0.01, -0.02, 0.1)
    T0, J = tool_pose_and_jacobian(arm, q, T_flange_tool)
    eps = 1e-6
    numeric = np.zeros((6, 7))
    for k in range(7):
        dq = q.copy()
        dq[0, k] += eps
        T1, _ = tool_pose_and_jacobian(arm, dq, T_flange_tool)
        numeric[:3, k] = (T1[0, :3, 3] - T0[0, :3, 3]) / eps
        dR = T1[0, :3, :3] @ T0[0, :3, :3].T
        numeric[3:, k] = np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]]) / (2 * eps)
    np.testing.assert_allclose(J[0], numeric, atol=1e-5)


def test_limits_and_errors():
    lim = get_arm("kinova").limits
    assert np.isinf(lim[0]).all() and lim[1, 1] == pytest.approx(math.radians(128.9), abs=1e-3)
    with pytest.raises(GeometryError, match="unknown arm"):
        get_arm("ur5")
    with pytest.raises(GeometryError, match=r"\(B, 7\)"):
        forward_kinematics(get_arm("franka"), np.zeros(7))
