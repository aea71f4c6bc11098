"""IK along tool paths: reachable paths pass, unreachable and limit-bound ones fail where they should."""

import math

import numpy as np
import pytest

from gym_pour import robots
from lerobot_particle.geometry import GeometryError
from lerobot_particle.planning import get_arm, tool_pose_and_jacobian, track_ik

TOOL = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.1], [0, 0, 0, 1]], dtype=float)


def home_path(name, K=40, dx_m=0.1):
    arm = get_arm(name)
    q0 = np.array(robots.ROBOTS[name].home_rad)
    T0, _ = tool_pose_and_jacobian(arm, q0[None], TOOL)
    path = np.repeat(T0, K, axis=0)[None].copy()
    path[0, :, 0, 3] += np.linspace(0.0, dx_m, K)
    return arm, q0, path


@pytest.mark.parametrize("name", ["franka", "kinova"])
def test_a_short_straight_path_is_followed(name):
    arm, q0, path = home_path(name)
    ik = track_ik(arm, path, q0, TOOL)
    assert ik.feasible.all() and ik.reached.all() and ik.first_failure[0] == -1
    tool, _ = tool_pose_and_jacobian(arm, ik.q[0], TOOL)
    np.testing.assert_allclose(tool[:, :3, 3], path[0, :, :3, 3], atol=2e-3)
    # warm-started: the joint path is continuous (no branch jumps)
    assert np.abs(np.diff(ik.q[0], axis=0)).max() < 0.1


def test_a_path_out_of_reach_fails_where_it_leaves_the_workspace():
    arm, q0, path = home_path("franka", K=50, dx_m=1.6)
    ik = track_ik(arm, path, q0, TOOL)
    assert not ik.feasible[0]
    reach = path[0, :, 0, 3] - path[0, 0, 0, 3]
    # the Panda reaches ~0.85 m from its shoulder: it fails part-way, not at the start
    assert 0.1 < reach[ik.first_failure[0]] < 1.2


def test_a_joint_limit_margin_makes_a_path_infeasible():
    arm, q0, path = home_path("franka")
    ok = track_ik(arm, path, q0, TOOL, min_margin_rad=0.0)
    margin = ok.margin_rad[0].min()
    tight = track_ik(arm, path, q0, TOOL, min_margin_rad=margin + math.radians(1))
    assert ok.feasible[0] and not tight.feasible[0]


def test_batches_are_independent():
    arm, q0, path = home_path("franka")
    far = path.copy()
    far[0, :, 0, 3] += np.linspace(0.0, 1.5, path.shape[1])
    both = track_ik(arm, np.concatenate([path, far]), q0, TOOL)
    assert both.feasible.tolist() == [True, False]


def test_bad_inputs_raise():
    arm, q0, path = home_path("franka")
    with pytest.raises(GeometryError, match="B, K, 4, 4"):
        track_ik(arm, path[0], q0, TOOL)
    with pytest.raises(GeometryError, match="q_start"):
        track_ik(arm, path, q0[:6], TOOL)
