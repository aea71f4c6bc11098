"""The closed-loop servo (planning/closed_loop.py): estimators with known answers, the
corrections it applies, its deadbands and its waiting."""

import math

import numpy as np
import pytest

from lerobot_particle import geometry as g
from lerobot_particle.geometry.transforms import matrix_to_quaternion_wxyz, pose_from_position_quaternion
from lerobot_particle.planning.closed_loop import PlanServo, ServoConfig, slip_transform


def _half_cylinder(rng, n=64, radius=0.03, height=0.15, base=(0.5, 0.1, 0.0)):
    return g.cylinder_surface_points(n, rng, radius_m=radius, height_m=height, base=base, front_only=True)


def _turned(points, R, about):
    return (points - about) @ R.T + about


def _plan(K=40, lift_m=0.2):
    """Relative actions (K, 7): a straight lift, no rotation."""
    out = np.zeros((K, 7), dtype=np.float32)
    out[:, 2] = np.linspace(0.0, lift_m, K)
    out[:, 3] = 1.0
    return out


def _matrix(action):
    return pose_from_position_quaternion(action[:3], action[3:7])


def test_round_object_axis_upright_half_shell():
    pts = _half_cylinder(np.random.default_rng(0), n=400)
    point, direction, top = g.round_object_axis(pts)
    np.testing.assert_allclose(point[:2], [0.5, 0.1], atol=1e-9)  # the axis, not the half-shell's centroid
    np.testing.assert_allclose(direction, [0, 0, 1], atol=1e-9)
    assert 0.14 < top <= 0.15


def test_round_object_axis_tilted():
    pts = _half_cylinder(np.random.default_rng(1), n=2000)
    R = g.axis_angle_matrix([0, 1, 0], math.radians(10))
    base = np.array([0.5, 0.1, 0.0])
    _, direction, _ = g.round_object_axis(_turned(pts, R, base))
    # the slice fits see the tilted cylinder's horizontal sections (ellipses): close to the truth
    assert math.degrees(math.acos(direction @ R[:, 2])) < 1.5


def test_round_object_axis_rejects_flat_or_tiny_clouds():
    with pytest.raises(g.GeometryError):
        g.round_object_axis(np.zeros((4, 3)))
    flat = np.c_[np.random.default_rng(0).random((20, 2)), np.zeros(20)]
    with pytest.raises(g.GeometryError):
        g.round_object_axis(flat)


def test_slip_transform_identity_and_known_motion():
    ref = (np.array([0.5, 0.1, 0.07]), np.array([0.0, 0.0, 1.0]), 0.15)
    np.testing.assert_allclose(slip_transform(ref, ref), np.eye(4), atol=1e-12)
    moved = (ref[0] + [0.01, 0.0, -0.015], ref[1], ref[2] - 0.015)
    W = slip_transform(ref, moved)
    np.testing.assert_allclose(W[:3, :3], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(W[:3, 3], [0.01, 0.0, -0.015], atol=1e-12)
    # a turned axis: the top point goes to the current top point
    u = np.array([math.sin(0.2), 0.0, math.cos(0.2)])
    turned = (ref[0], u, 0.14)
    W = slip_transform(ref, turned)
    top0 = np.array([0.5, 0.1, 0.15])
    top1 = ref[0] + u * (0.14 - ref[0][2]) / u[2]
    np.testing.assert_allclose(W[:3, :3] @ top0 + W[:3, 3], top1, atol=1e-12)
    np.testing.assert_allclose(W[:3, :3] @ [0, 0, 1], u, atol=1e-12)


def test_servo_without_observations_replays_the_plan():
    rng = np.random.default_rng(0)
    plan = _plan()
    servo = PlanServo(plan, _half_cylinder(rng, base=(0.7, 0.0, 0.0)), _half_cylinder(rng), np.eye(4))
    got = np.stack([servo.next_action() for _ in range(len(plan) + 5)])
    np.testing.assert_allclose(got[: len(plan) - 1], plan[1:], atol=1e-6)
    np.testing.assert_allclose(got[-1], plan[-1], atol=1e-6)  # the last frame is held
    assert servo.finished and servo.waited == 0


def test_servo_follows_a_moved_cup_ramped_and_waits():
    rng = np.random.default_rng(0)
    plan = _plan()
    cup0 = _half_cylinder(rng, n=64, radius=0.04, height=0.1, base=(0.7, 0.0, 0.0))
    servo = PlanServo(plan, cup0, _half_cylinder(rng), np.eye(4))
    for _ in range(5):
        servo.next_action()
    shift = np.array([0.05, -0.02, 0.0])
    servo.observe(cup0 + shift, _half_cylinder(rng), np.eye(4))
    np.testing.assert_allclose(servo.cup_target[:3, 3], shift, atol=1e-9)
    steps = [servo.next_action() for _ in range(12)]
    moves = np.diff(np.stack([s[:3] for s in steps]), axis=0)
    assert np.linalg.norm(moves[:, :2], axis=1).max() <= ServoConfig().ramp_m_per_step + 1e-6  # ramped
    np.testing.assert_allclose(steps[-1][:2], shift[:2], atol=1e-6)  # then fully applied
    assert servo.waited >= 4  # the plan waited while most of the 5.4 cm was still to come
    np.testing.assert_allclose(steps[-1][2], plan[5 + 12 - servo.waited, 2], atol=1e-6)


def test_servo_ignores_what_perception_noise_reaches():
    rng = np.random.default_rng(0)
    plan = _plan()
    cup0 = _half_cylinder(rng, radius=0.04, height=0.1, base=(0.7, 0.0, 0.0))
    servo = PlanServo(plan, cup0, _half_cylinder(rng), np.eye(4))
    servo.observe(cup0 + [0.003, 0.0, 0.0], _half_cylinder(rng), np.eye(4))
    np.testing.assert_allclose(servo.cup_target, np.eye(4))
    np.testing.assert_allclose(servo.slip_target, np.eye(4), atol=1e-12)


def test_servo_corrects_a_slip_in_the_hand():
    """A bottle that slipped 1.5 cm down and turned 10 deg is put back where the plan wants it:
    the corrected action applied to the slipped bottle gives the planned bottle."""
    rng = np.random.default_rng(3)
    plan = _plan()
    bottle0 = _half_cylinder(rng, n=600)
    T_tool0 = np.eye(4)
    T_tool0[:3, 3] = [0.5, 0.16, 0.08]  # the hand at the grasp point, behind the bottle
    servo = PlanServo(plan, _half_cylinder(rng, base=(0.7, 0.0, 0.0)), bottle0, T_tool0, ServoConfig(correct_slip=True))
    grasp = T_tool0[:3, 3]
    R = g.axis_angle_matrix([0, 1, 0], math.radians(10))
    S = np.eye(4)
    S[:3, :3] = R
    S[:3, 3] = grasp - R @ grasp + [0.0, 0.0, -0.015]  # world frame, at the first frame's pose
    for k in range(servo.config.slip_window):
        D = _matrix(plan[k + 1])  # the hand has lifted a little
        seen = (S[:3, :3] @ _half_cylinder(rng, n=600).T).T + S[:3, 3]
        servo.observe(_half_cylinder(rng, base=(0.7, 0.0, 0.0)), seen @ D[:3, :3].T + D[:3, 3], D @ T_tool0)
    W_inv = servo.slip_target
    top = np.array([0.5, 0.1, 0.15])
    # the corrected displacement moves the slipped bottle's top where the plan moves the unslipped one
    for k in (10, 30):
        A = _matrix(plan[k])
        corrected = A @ W_inv
        slipped_top = S[:3, :3] @ top + S[:3, 3]
        np.testing.assert_allclose(corrected[:3, :3] @ slipped_top + corrected[:3, 3], A[:3, :3] @ top + A[:3, 3],
                                   atol=0.003)
    assert math.degrees(g.rotation_angle(W_inv[:3, :3])) == pytest.approx(10, abs=1.5)


def test_servo_keeps_the_slip_once_the_hand_turns():
    rng = np.random.default_rng(0)
    plan = _plan()
    bottle0 = _half_cylinder(rng, n=300)
    servo = PlanServo(plan, _half_cylinder(rng, base=(0.7, 0.0, 0.0)), bottle0, np.eye(4), ServoConfig(correct_slip=True))
    turned = np.eye(4)
    turned[:3, :3] = g.axis_angle_matrix([1, 0, 0], math.radians(60))
    servo.observe(_half_cylinder(rng, base=(0.7, 0.0, 0.0)), bottle0 + [0.0, 0.0, 0.03], turned)
    np.testing.assert_allclose(servo.slip_target, np.eye(4))  # not estimated: the camera sees another side


def test_slip_correction_is_off_by_default():
    rng = np.random.default_rng(0)
    bottle0 = _half_cylinder(rng, n=300)
    servo = PlanServo(_plan(), _half_cylinder(rng, base=(0.7, 0.0, 0.0)), bottle0, np.eye(4))
    for _ in range(3):
        servo.observe(_half_cylinder(rng, base=(0.7, 0.0, 0.0)), bottle0 + [0.0, 0.0, -0.03], np.eye(4))
    np.testing.assert_allclose(servo.slip_target, np.eye(4))


def test_servo_without_an_arm_has_no_slip_estimate():
    rng = np.random.default_rng(0)
    servo = PlanServo(_plan(), _half_cylinder(rng, base=(0.7, 0.0, 0.0)), _half_cylinder(rng), None,
                      ServoConfig(correct_slip=True))
    servo.observe(_half_cylinder(rng, base=(0.7, 0.0, 0.0)), _half_cylinder(rng) + 0.05, None)
    np.testing.assert_allclose(servo.slip_target, np.eye(4))


def test_servo_action_format():
    rng = np.random.default_rng(0)
    servo = PlanServo(_plan(), _half_cylinder(rng, base=(0.7, 0.0, 0.0)), _half_cylinder(rng), np.eye(4))
    a = servo.next_action()
    assert a.shape == (7,) and a.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(a[3:]), 1.0, atol=1e-6)
    np.testing.assert_allclose(a[3:], matrix_to_quaternion_wxyz(np.eye(3)), atol=1e-6)


def _tilting_plan(K=30, tilt_deg=120.0, opening=(0.5, 0.1, 0.15)):
    """Relative actions (K, 7): the bottle turns about its opening about world x to ``tilt_deg``."""
    o = np.asarray(opening)
    out = np.zeros((K, 7), dtype=np.float32)
    for k, a in enumerate(np.radians(np.linspace(0.0, tilt_deg, K))):
        R = g.axis_angle_matrix([1.0, 0.0, 0.0], float(a))
        out[k, :3] = o - R @ o
        out[k, 3:] = matrix_to_quaternion_wxyz(R)
    return out


def test_holding_keeps_the_plans_frame_and_ending_the_pour_turns_back_about_opening_then_base():
    rng = np.random.default_rng(0)
    opening, base = np.array([0.5, 0.1, 0.15]), np.array([0.5, 0.1, -0.05])
    plan = _tilting_plan(opening=opening)
    servo = PlanServo(plan, _half_cylinder(rng, base=(0.7, 0.0, 0.0)), _half_cylinder(rng), np.eye(4))
    for _ in range(20):
        servo.next_action()
    servo.holding = True
    held = [servo.next_action() for _ in range(3)]
    np.testing.assert_allclose(held[0], held[-1], atol=1e-7)
    assert servo.held == 3 and servo.step == 20
    servo.holding = False
    servo.pace = 2  # one plan frame every second step
    paced = [servo.next_action() for _ in range(4)]
    assert servo.step == 22 and np.allclose(paced[0], held[-1]) and np.allclose(paced[1], paced[2])
    servo.backing = True  # a strong stream: back along the plan
    servo.next_action()
    assert servo.step == 21
    D = _matrix(servo.next_action())
    tilt_at_stop = math.degrees(g.rotation_angle(D[:3, :3]))
    servo.end_pour(opening, [0.0, 0.0, 1.0], base, math.radians(60), 3, math.radians(20), 10)
    assert not servo.holding and not servo.backing and servo.pour_ended_at == servo.step
    rest = [_matrix(servo.next_action()) for _ in range(20)]
    tilts = [math.degrees(g.rotation_angle(A[:3, :3])) for A in rest]
    assert tilts[2] == pytest.approx(tilt_at_stop - 60, abs=1e-4)  # the quick cut, then the slow turn
    assert tilts[12] == pytest.approx(20.0, abs=1e-4) and tilts[-1] == pytest.approx(20.0, abs=1e-4)
    assert np.all(np.diff(tilts[:13]) < 0)
    for A in rest[:3]:  # the cut turns about the opening: it stays over the cup
        np.testing.assert_allclose(A[:3, :3] @ opening + A[:3, 3], D[:3, :3] @ opening + D[:3, 3], atol=1e-9)
    base_after_cut = rest[2][:3, :3] @ base + rest[2][:3, 3]
    for A in rest[3:]:  # then about the base: it stays where the cut left it, and the opening rises
        np.testing.assert_allclose(A[:3, :3] @ base + A[:3, 3], base_after_cut, atol=1e-9)
    assert (rest[-1][:3, :3] @ opening + rest[-1][:3, 3])[2] > (rest[2][:3, :3] @ opening + rest[2][:3, 3])[2]
    assert servo.finished


def test_the_cut_about_a_point_behind_the_opening_raises_the_opening_and_keeps_that_point():
    """end_pour(pivot_m=0.05): the quick cut turns about the point on the bottle's axis 5 cm from the
    opening toward the base; it stays put, and the opening, which the cut about itself keeps in place,
    rises (by 5 cm x (cos 60 - cos 120) = 5 cm for a cut from 120 to 60 degrees)."""
    rng = np.random.default_rng(0)
    opening, base = np.array([0.5, 0.1, 0.15]), np.array([0.5, 0.1, -0.05])
    servo = PlanServo(_tilting_plan(opening=opening), _half_cylinder(rng, base=(0.7, 0.0, 0.0)), _half_cylinder(rng), np.eye(4))
    for _ in range(29):
        servo.next_action()
    D = _matrix(servo.next_action())  # the plan's last frame: tilted 120 degrees about the opening
    axis = D[:3, :3] @ np.array([0.0, 0.0, 1.0])
    pivot = D[:3, :3] @ opening + D[:3, 3] - 0.05 * axis
    servo.end_pour(opening, [0.0, 0.0, 1.0], base, math.radians(60), 3, math.radians(20), 10, pivot_m=0.05)
    cut = [_matrix(servo.next_action()) for _ in range(3)]
    for A in cut:
        np.testing.assert_allclose(A[:3, :3] @ (opening - 0.05 * np.array([0.0, 0.0, 1.0])) + A[:3, 3], pivot, atol=1e-9)
    rise = (cut[-1][:3, :3] @ opening + cut[-1][:3, 3])[2] - (D[:3, :3] @ opening + D[:3, 3])[2]
    assert rise == pytest.approx(0.05, abs=1e-6)


def test_the_cut_that_keeps_its_height_lifts_the_bottle_so_that_nothing_goes_down():
    """end_pour(keep_height=True): turned about the opening from past horizontal, the base would swing
    down (onto the cup's rim, in gym_pour); each frame of the quick cut is lifted by that drop, so the
    opening stays above the cup (only higher) and neither end goes below its height at the stop."""
    rng = np.random.default_rng(0)
    opening, base = np.array([0.5, 0.1, 0.15]), np.array([0.5, 0.1, -0.05])

    def cut(keep_height):
        servo = PlanServo(_tilting_plan(opening=opening), _half_cylinder(rng, base=(0.7, 0.0, 0.0)), _half_cylinder(rng),
                          np.eye(4))
        for _ in range(29):
            servo.next_action()
        D = _matrix(servo.next_action())  # tilted 120 degrees about the opening
        servo.end_pour(opening, [0.0, 0.0, 1.0], base, math.radians(60), 3, math.radians(20), 10, keep_height=keep_height)
        return D, [_matrix(servo.next_action()) for _ in range(3)]

    def at(A, p):
        return A[:3, :3] @ p + A[:3, 3]
    D, plain = cut(False)
    _, lifted = cut(True)
    assert at(plain[-1], base)[2] < at(D, base)[2] - 0.1  # 20 cm x (cos 60 - cos 120) = 20 cm down
    for P, L in zip(plain, lifted):
        np.testing.assert_allclose(L[:3, :3], P[:3, :3], atol=1e-6)  # the same turn (float32 actions)
        for p in (opening, base):
            assert at(L, p)[2] >= at(D, p)[2] - 1e-6
        np.testing.assert_allclose(at(L, opening)[:2], at(D, opening)[:2], atol=1e-6)  # over the same point
    assert at(lifted[-1], base)[2] == pytest.approx(at(D, base)[2], abs=1e-6)  # the base, the lower end, stays level
    assert at(lifted[-1], opening)[2] - at(D, opening)[2] == pytest.approx(0.2, abs=1e-6)
