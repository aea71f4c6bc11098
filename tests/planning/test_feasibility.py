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


def lowered_home_path(name, K=40, drop_m=0.4):
    """The arm at home and its tool (no offset) lowered straight down by drop_m over K steps."""
    arm = get_arm(name)
    q0 = np.array(robots.ROBOTS[name].home_rad)
    T0, _ = tool_pose_and_jacobian(arm, q0[None], np.eye(4))
    path = np.repeat(T0, K, axis=0)[None].copy()
    path[0, :, 2, 3] -= np.linspace(0.0, drop_m, K)
    return arm, q0, T0, path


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


@pytest.mark.parametrize("free_spin", [False, True])
def test_each_path_solves_as_it_would_alone_bit_for_bit(free_spin):
    """The planner batches (candidate, pose reference) pairs of different lengths into one IK
    call: a path's numbers must not depend on the other paths in the batch, nor on padding it
    with more steps (TrackIK.restricted cuts the padding off)."""
    arm, q0, path = home_path("kinova", K=30)
    far, turned = path.copy(), path.copy()
    far[0, :, 0, 3] += np.linspace(0.0, 1.5, path.shape[1])  # fails part-way
    turned[0, :, :3, :3] = np.einsum("kij,jl->kil", g_rotz(np.linspace(0.0, 2.5, path.shape[1])), path[0, 0, :3, :3])
    padded = np.concatenate([path, np.repeat(path[:, -1:], 12, axis=1)], axis=1)
    kw = {"spin_axis_tool": (np.zeros(3), np.array([0.0, 0.0, 1.0]))} if free_spin else {}
    kw["floor_clearance_m"] = 0.05
    alone = [track_ik(arm, p, q0, TOOL, **kw) for p in (path, far, turned)]
    batch = track_ik(arm, np.concatenate([np.concatenate([far, turned], axis=1)[:, :42], padded,
                                          np.concatenate([turned, far], axis=1)[:, :42]]), q0, TOOL, **kw)
    margin = math.radians(2.0)
    for ik, rows in ((alone[0], slice(1, 2)), (alone[1], slice(0, 1)), (alone[2], slice(2, 3))):
        cut = batch.restricted(rows, 30, margin)
        for field in ("q", "reached", "margin_rad", "first_failure", "spin_rad", "tool_poses", "above_floor"):
            a, b = getattr(ik, field), getattr(cut, field)
            assert (a is None and b is None) or np.array_equal(a, b), field
    assert alone[0].feasible[0] and not alone[1].feasible[0]


def g_rotz(angles_rad):
    c, s = np.cos(angles_rad), np.sin(angles_rad)
    R = np.zeros((len(angles_rad), 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    return R


def test_bad_inputs_raise():
    arm, q0, path = home_path("franka")
    with pytest.raises(GeometryError, match="B, K, 4, 4"):
        track_ik(arm, path[0], q0, TOOL)
    with pytest.raises(GeometryError, match="q_start"):
        track_ik(arm, path, q0[:6], TOOL)


def _spin_only_path(arm, q0, turns_deg, K=60):
    """Tool poses that spin the held object about the vertical line through the tool point."""
    from scipy.spatial.transform import Rotation

    T0, _ = tool_pose_and_jacobian(arm, q0[None], np.eye(4))
    T0 = T0[0]
    path = np.repeat(T0[None], K, axis=0)
    for k, a in enumerate(np.radians(np.linspace(0.0, turns_deg, K))):
        D = np.eye(4)
        D[:3, :3] = Rotation.from_rotvec([0.0, 0.0, a]).as_matrix()
        D[:3, 3] = T0[:3, 3] - D[:3, :3] @ T0[:3, 3]
        path[k] = D @ T0
    axis_tool = (np.zeros(3), T0[:3, :3].T @ np.array([0.0, 0.0, 1.0]))
    return path[None], axis_tool


@pytest.mark.parametrize("name", ["franka", "kinova"])
def test_a_free_spin_absorbs_a_turn_no_wrist_can_make(name):
    """Turning a round bottle 400 degrees about its own axis moves none of its points: plain IK
    must turn the wrist past its limits (or fail), the free spin does not move the arm at all."""
    arm = get_arm(name)
    q0 = np.array(robots.ROBOTS[name].home_rad)
    path, axis_tool = _spin_only_path(arm, q0, 400.0)
    free = track_ik(arm, path, q0, np.eye(4), spin_axis_tool=axis_tool)
    assert free.feasible[0]
    np.testing.assert_allclose(free.q[0], np.repeat(q0[None], path.shape[1], axis=0), atol=0.1)
    np.testing.assert_allclose(np.degrees(free.spin_rad[0, -1]), -400.0, atol=5.0)  # the joints take the rest
    # what the arm reaches is the planned motion up to a spin: position and axis direction kept
    np.testing.assert_allclose(free.tool_poses[0, :, :3, 3], path[0, :, :3, 3], atol=2e-3)
    np.testing.assert_allclose(free.tool_poses[0, :, :3, :3] @ axis_tool[1], path[0, :, :3, :3] @ axis_tool[1], atol=0.02)
    if name == "franka":  # joint 7 turns +-166 degrees: the plain IK loses the path
        assert not track_ik(arm, path, q0, np.eye(4)).feasible[0]


def test_the_free_spin_axis_is_checked():
    arm = get_arm("franka")
    q0 = np.array(robots.PANDA.home_rad)
    path, _ = _spin_only_path(arm, q0, 10.0, K=3)
    with pytest.raises(GeometryError, match="spin_axis_tool"):
        track_ik(arm, path, q0, np.eye(4), spin_axis_tool=(np.zeros(3), np.array([0.0, 0.0, 2.0])))


def test_a_path_that_swings_the_wrist_into_the_floor_fails_there():
    """Lowering the tool 40 cm from the UR5e's home: the wrist drops with it; with a floor at
    z = 0 and 8 cm of clearance the path fails where a wrist point comes lower than that, and
    not before; without the floor it is followed to the end."""
    from lerobot_particle.planning import joint_positions

    arm, q0, T0, path = lowered_home_path("ur5e")
    free = track_ik(arm, path, q0, np.eye(4))
    floor = track_ik(arm, path, q0, np.eye(4), floor_clearance_m=0.08)
    lowest = joint_positions(arm, free.q[0])[..., 2].min(axis=1)
    assert free.feasible[0] and lowest[0] > 0.08 and lowest[-1] < 0.08
    first_low = int(np.argmax(lowest < 0.08))
    assert floor.first_failure[0] == first_low and floor.above_floor[0, :first_low].all()
    np.testing.assert_array_equal(floor.q[0, :first_low], free.q[0, :first_low])


def _cup_cloud(centre_xy, radius=0.04, height=0.08, n=60, seed=0):
    rng = np.random.default_rng(seed)
    a = rng.uniform(0, 2 * np.pi, n)
    return np.c_[centre_xy[0] + radius * np.cos(a), centre_xy[1] + radius * np.sin(a), rng.uniform(0, height, n)]


def test_a_hand_driven_into_the_cup_fails_where_it_comes_too_close():
    """The Franka's tool lowered 40 cm from home, straight down: a cup standing under the hand
    (seen as a cloud) is reached where a hand or wrist point comes within the clearance of its
    cylinder, and not before; a cup 40 cm aside is never reached."""
    from lerobot_particle.planning import joint_positions
    from lerobot_particle.planning.feasibility import target_clearance_failures

    arm, q0, T0, path = lowered_home_path("franka")
    ik = track_ik(arm, path, q0, np.eye(4))
    assert ik.feasible[0]
    tool = path[..., :3, 3]
    under = _cup_cloud(T0[0, :2, 3])
    first = target_clearance_failures(arm, ik.q, tool, under, clearance_m=0.05, held_radius_m=0.0)[0]
    # by hand: the lowest checked point, 1 cm up the hand from the tool point (the hand hangs
    # straight down over the cup's axis), against the cup's top + clearance
    joints = joint_positions(arm, ik.q[0])
    up = joints[:, -1] - tool[0]
    lowest = tool[0, :, 2] + 0.01 * up[:, 2] / np.linalg.norm(up, axis=1)
    assert first == int(np.argmax(lowest < under[:, 2].max() + 0.05)) and first > 0
    aside = _cup_cloud(T0[0, :2, 3] + [0.0, 0.4])
    assert target_clearance_failures(arm, ik.q, tool, aside, clearance_m=0.05, held_radius_m=0.0)[0] == -1
    # a target cloud with no round wall (a flat face) is taken about its centroid, not refused
    flat = under.copy()
    flat[:, 1] = T0[0, 1, 3]
    assert target_clearance_failures(arm, ik.q, tool, flat, clearance_m=0.05, held_radius_m=0.0)[0] >= 0
    # the part of the hand within the held object's radius of the tool point is not checked
    held = target_clearance_failures(arm, ik.q, tool, under, clearance_m=0.05, held_radius_m=0.1)[0]
    assert held > first


def test_checking_only_some_steps_answers_those_steps_as_checking_all_does():
    """``checked`` leaves the unchecked steps clear and every checked step's answer as it is
    when every step is checked (the planner checks a path only before its first IK failure)."""
    from lerobot_particle.planning.feasibility import target_clearance_failures

    arm, q0, T0, path = lowered_home_path("franka")
    ik = track_ik(arm, path, q0, np.eye(4))
    q, tool = np.concatenate([ik.q] * 3), np.concatenate([path[..., :3, 3]] * 3)  # (3, K, ...)
    under = _cup_cloud(T0[0, :2, 3])
    full = target_clearance_failures(arm, q, tool, under, clearance_m=0.05, held_radius_m=0.02, per_step=True)
    assert full.any() and not full.all()
    K = q.shape[1]
    checked = np.arange(K)[None, :] < np.array([[K], [int(np.argmax(full[1])) + 3], [2]])
    part = target_clearance_failures(arm, q, tool, under, clearance_m=0.05, held_radius_m=0.02, per_step=True,
                                     checked=checked)
    np.testing.assert_array_equal(part[checked], full[checked])
    assert not part[~checked].any()
    first = target_clearance_failures(arm, q, tool, under, clearance_m=0.05, held_radius_m=0.02, checked=checked)
    assert first[0] == first[1] == int(np.argmax(full[0])) and first[2] == -1
    nothing = target_clearance_failures(arm, q, tool, under, clearance_m=0.05, held_radius_m=0.02,
                                        checked=np.zeros_like(checked))
    assert (nothing == -1).all()
    with pytest.raises(GeometryError, match="checked"):
        target_clearance_failures(arm, q, tool, under, clearance_m=0.05, held_radius_m=0.02, checked=checked[:, :-1])


def test_a_bad_target_clearance_is_refused():
    from lerobot_particle.policy import ParticleDiffusionConfig, ParticlePolicyError

    # on by default (the UR5e grid 96/96 with it, 74/96 without); the thesis' preset turns both clearances off
    assert ParticleDiffusionConfig(device="cpu").feasibility_target_clearance_m == 0.05
    assert ParticleDiffusionConfig(device="cpu").feasibility_floor_clearance_m == 0.08
    assert ParticleDiffusionConfig(device="cpu", feasibility_target_clearance_m=None).feasibility_target_clearance_m is None
    for bad in (-0.01, 0.5):
        with pytest.raises(ParticlePolicyError, match="feasibility_target_clearance_m"):
            ParticleDiffusionConfig(device="cpu", feasibility_target_clearance_m=bad)


def test_finger_points_sit_on_the_pads_outer_faces_either_side_of_the_held_object():
    from lerobot_particle.planning.feasibility import FINGER_ACROSS_M, FINGER_ALONG_APPROACH_M, FINGER_OUTSIDE_HELD_M, finger_points_tool

    F = finger_points_tool(0.035)
    assert F.shape == (2 * len(FINGER_ACROSS_M) * len(FINGER_ALONG_APPROACH_M), 3)
    np.testing.assert_allclose(np.abs(F[:, 1]), 0.035 + FINGER_OUTSIDE_HELD_M)
    assert (F[:, 1] > 0).sum() == len(F) // 2  # one pad each side
    assert sorted(set(np.round(F[:, 0], 6))) == sorted(FINGER_ACROSS_M)
    assert sorted(set(np.round(F[:, 2], 6))) == sorted(FINGER_ALONG_APPROACH_M)
    # every corner of both outer faces is checked
    for side in (1, -1):
        for x in (min(FINGER_ACROSS_M), max(FINGER_ACROSS_M)):
            for z in (min(FINGER_ALONG_APPROACH_M), max(FINGER_ALONG_APPROACH_M)):
                assert np.any(np.all(np.isclose(F, [x, side * (0.035 + FINGER_OUTSIDE_HELD_M), z]), axis=1))


def test_a_finger_beside_the_cup_fails_where_the_hand_alone_is_clear():
    """The Franka's tool lowered from home beside a cup: the hand's centre line (the held object's
    radius skipped) stays clear, while the finger on the cup's side, turned toward it by the
    tool's rotation, enters it; with no rotations given the fingers are not checked."""
    from lerobot_particle.planning.feasibility import FINGER_OUTSIDE_HELD_M, target_clearance_failures

    arm, q0, T0, path = lowered_home_path("franka")
    ik = track_ik(arm, path, q0, np.eye(4))
    tool = path[..., :3, 3]
    y_tool = T0[0, :3, 1]  # the closing direction, horizontal at home
    held = 0.03
    # a cup whose wall comes 2 cm past where the +y finger hangs, its top 10 cm under the lowest tool point
    reach = held + FINGER_OUTSIDE_HELD_M
    centre = T0[0, :2, 3] + y_tool[:2] / np.linalg.norm(y_tool[:2]) * (reach + 0.04 - 0.02)
    cup = _cup_cloud(centre, radius=0.04, height=float(tool[0, -1, 2]) + 0.01)
    kwargs = dict(clearance_m=0.0, held_radius_m=held)
    assert target_clearance_failures(arm, ik.q, tool, cup, **kwargs)[0] == -1
    R = path[..., :3, :3]
    hit = target_clearance_failures(arm, ik.q, tool, cup, tool_rotations=R, finger_clearance_m=0.0, **kwargs)[0]
    assert hit >= 0
    # the fingers turned 90 degrees about the approach axis point away from the cup: clear again
    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    assert target_clearance_failures(arm, ik.q, tool, cup, tool_rotations=R @ turn, finger_clearance_m=0.0,
                                     **kwargs)[0] == -1
    with pytest.raises(GeometryError, match="tool_rotations"):
        target_clearance_failures(arm, ik.q, tool, cup, tool_rotations=R[:, :-1], finger_clearance_m=0.0, **kwargs)


def test_the_held_bottle_entering_the_cup_fails_where_the_fingers_are_clear():
    """The Franka's tool lowered from home beside a cup whose wall stays 2 cm outside the +y
    finger's pad: clear; the held object's body, a point 1 cm past that wall in the tool frame,
    enters the cup there and fails the path, at the step the tool comes below the cup's top."""
    from lerobot_particle.planning.feasibility import FINGER_OUTSIDE_HELD_M, target_clearance_failures

    arm, q0, T0, path = lowered_home_path("franka")
    ik = track_ik(arm, path, q0, np.eye(4))
    tool = path[..., :3, 3]
    y_tool = T0[0, :3, 1] / np.linalg.norm(T0[0, :2, 1])
    held = 0.03
    reach = held + FINGER_OUTSIDE_HELD_M
    centre = T0[0, :2, 3] + y_tool[:2] * (reach + 0.02 + 0.04)  # its wall 2 cm past the pad's face
    cup = _cup_cloud(centre, radius=0.04, height=float(tool[0, -1, 2]) + 0.01)
    kwargs = dict(clearance_m=0.0, held_radius_m=held, tool_rotations=path[..., :3, :3], finger_clearance_m=0.0)
    assert target_clearance_failures(arm, ik.q, tool, cup, **kwargs)[0] == -1
    into_wall = np.array([[0.0, reach + 0.03, 0.0]])
    hit = target_clearance_failures(arm, ik.q, tool, cup, held_points_tool=into_wall, **kwargs)[0]
    assert hit >= 0
    # the tool is lowered: the point enters the cup where the tool comes below its top, not before
    assert tool[0, hit, 2] < cup[:, 2].max() <= tool[0, hit - 1, 2]


def test_the_held_bottle_is_checked_without_fingers_and_kept_above_the_table():
    """The lifted protocol has no fingers to check, but the held body still fails a path that
    drives it into the cup's wall (at the same step as with the fingers), and one that lowers it
    more than HELD_BODY_FLOOR_TOLERANCE_M into the table (z = 0), not one that stays above."""
    from lerobot_particle.planning.feasibility import HELD_BODY_FLOOR_TOLERANCE_M, target_clearance_failures

    arm, q0, T0, path = lowered_home_path("franka")
    ik = track_ik(arm, path, q0, np.eye(4))
    tool, R = path[..., :3, 3], path[..., :3, :3]
    y_tool = T0[0, :3, 1] / np.linalg.norm(T0[0, :2, 1])
    centre = T0[0, :2, 3] + y_tool[:2] * 0.12
    cup = _cup_cloud(centre, radius=0.04, height=float(tool[0, -1, 2]) + 0.01)
    into_wall = np.array([[0.0, 0.09, 0.0]])
    kwargs = dict(clearance_m=0.0, held_radius_m=0.03, tool_rotations=R)
    with_fingers = target_clearance_failures(arm, ik.q, tool, cup, held_points_tool=into_wall, finger_clearance_m=0.0, **kwargs)
    alone = target_clearance_failures(arm, ik.q, tool, cup, held_points_tool=into_wall, **kwargs)
    assert alone[0] >= 0 and alone[0] == with_fingers[0]
    assert target_clearance_failures(arm, ik.q, tool, cup, **kwargs)[0] == -1  # nothing held: the hand alone is clear
    # the table: a point 5 cm above it at the start (straight below the tool), far from the cup
    far_cup = cup + np.array([1.0, 1.0, 0.0])
    start_z = float(tool[0, 0, 2])
    below = R[0, 0].T @ np.array([0.0, 0.0, 0.05 - start_z])
    per_step = target_clearance_failures(arm, ik.q, tool, far_cup, held_points_tool=below[None], per_step=True, **kwargs)[0]
    point_z = tool[0, :, 2] - start_z + 0.05
    np.testing.assert_array_equal(per_step, point_z < -HELD_BODY_FLOOR_TOLERANCE_M)
    assert per_step.any() and not per_step[:5].any()


def test_the_full_task_checks_the_fingers_and_the_lifted_protocol_does_not():
    from lerobot_particle.policy import ParticleDiffusionConfig, ParticlePolicyError
    from lerobot_particle.policy.configuration_particle import FULL_TASK_FINGER_CLEARANCE_M
    from lerobot_particle.policy.execution import planner_config

    assert planner_config(ParticleDiffusionConfig(device="cpu")).feasibility_finger_clearance_m is None
    full = ParticleDiffusionConfig(device="cpu", protocol="full")
    assert planner_config(full).feasibility_finger_clearance_m == FULL_TASK_FINGER_CLEARANCE_M
    full.feasibility_finger_clearance_m = 0.02
    assert planner_config(full).feasibility_finger_clearance_m == 0.02
    with pytest.raises(ParticlePolicyError, match="feasibility_finger_clearance_m"):
        ParticleDiffusionConfig(device="cpu", feasibility_finger_clearance_m=-0.01)
