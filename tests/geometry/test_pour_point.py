"""Where a trajectory pours: the opening at the deepest tilt, and its correction (known answers,
invariance, round trips, bad input)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lerobot_particle import geometry as g
from lerobot_particle.geometry import GeometryError

HEIGHT_M, RADIUS_M = 0.2, 0.03
CUP_RIM_M = 0.1


def _bottle(rng, base=(0.25, 0.05, 0.1)) -> np.ndarray:
    """The camera's half of an upright bottle standing on ``base`` (80 side points) and its rim
    (20 points at the top), metres."""
    side = g.cylinder_surface_points(80, rng, radius_m=RADIUS_M, height_m=HEIGHT_M, base=base, front_only=True)
    phi = rng.uniform(-np.pi, 0.0, 20)
    rim = np.stack([base[0] + RADIUS_M * np.cos(phi), base[1] + RADIUS_M * np.sin(phi), np.full(20, base[2] + HEIGHT_M)],
                   axis=1)
    return np.concatenate([side, rim])


def _cup(rng) -> np.ndarray:
    """The camera's half of a cup at the origin, its rim at ``CUP_RIM_M``."""
    side = g.cylinder_surface_points(60, rng, radius_m=0.04, height_m=CUP_RIM_M, front_only=True)
    phi = rng.uniform(-np.pi, 0.0, 10)
    return np.concatenate([side, np.stack([0.04 * np.cos(phi), 0.04 * np.sin(phi), np.full(10, CUP_RIM_M)], axis=1)])


def _pour(bottle0: np.ndarray, opening_at_tilt, tilt_deg=135.0, T=60, k_tilt=30) -> np.ndarray:
    """A rigid track (T, N, 3) that tilts the bottle about the horizontal axis across the pour
    direction (from the bottle towards the cup at the origin) up to ``tilt_deg`` at frame
    ``k_tilt``, with its opening (centre of the top) then at ``opening_at_tilt`` (3,), and back."""
    base_xy = np.array([0.25, 0.05])
    opening0 = np.array([base_xy[0], base_xy[1], 0.1 + HEIGHT_M])
    u = -base_xy / np.linalg.norm(base_xy)
    lateral_axis = np.array([-u[1], u[0], 0.0])
    s = np.concatenate([np.linspace(0, 1, k_tilt + 1), np.linspace(1, 0, T - k_tilt)[1:]])
    track = np.empty((T, len(bottle0), 3))
    goal = np.asarray(opening_at_tilt, dtype=float)
    for t, st in enumerate(s):
        # tilt towards the cup: the top turns about -lateral_axis (right hand rule) towards +u
        R = Rotation.from_rotvec(-np.radians(tilt_deg) * st * lateral_axis).as_matrix()
        opening = (1 - st) * opening0 + st * goal
        track[t] = (bottle0 - opening0) @ R.T + opening
    return track


def _world(offset, cup_xy=(0.0, 0.0)):
    """The world point of an (along, lateral, above_rim) offset for the bottle at (0.25, 0.05)."""
    base_xy = np.array([0.25, 0.05])
    u = (np.asarray(cup_xy) - base_xy) / np.linalg.norm(np.asarray(cup_xy) - base_xy)
    v = np.array([-u[1], u[0]])
    return np.array([*(np.asarray(cup_xy) + offset[0] * u + offset[1] * v), CUP_RIM_M + offset[2]])


def test_opening_point_is_the_top_of_the_axis_not_of_the_visible_half(rng):
    pts = _bottle(rng)
    np.testing.assert_allclose(g.opening_point(pts), [0.25, 0.05, 0.1 + HEIGHT_M], atol=1e-9)
    assert np.linalg.norm(pts[:, :2].mean(axis=0) - [0.25, 0.05]) > 0.01  # the centroid is off the axis


def test_opening_point_is_not_pulled_by_a_narrower_neck(rng):
    body = g.cylinder_surface_points(60, rng, radius_m=RADIUS_M, height_m=0.13, base=(0.25, 0.05, 0.1), front_only=True)
    neck = g.cylinder_surface_points(30, rng, radius_m=0.0175, height_m=0.07, base=(0.25, 0.05, 0.23), front_only=True)
    top = np.array([[0.25, 0.05 - 0.0175, 0.1 + HEIGHT_M]])
    pts = np.concatenate([body, neck, top])
    np.testing.assert_allclose(g.opening_point(pts), [0.25, 0.05, 0.1 + HEIGHT_M], atol=1e-9)
    one_circle, _ = g.vertical_axis_xy(pts)  # what a single circle through body and neck gives
    assert np.linalg.norm(one_circle - [0.25, 0.05]) > 0.003


def test_pour_point_offset_known_answer(rng):
    bottle, cup = _bottle(rng), _cup(rng)
    want = np.array([-0.015, 0.006, 0.04])
    track = _pour(bottle, _world(want))
    got, k = g.pour_point_offset(track, cup)
    assert k == 30
    np.testing.assert_allclose(got, want, atol=1e-6)


def test_pour_point_offset_is_invariant_to_moving_the_scene_about_the_vertical(rng):
    bottle, cup = _bottle(rng), _cup(rng)
    track = _pour(bottle, _world([0.01, -0.02, 0.05]))
    Rz = Rotation.from_euler("z", 1.1).as_matrix()
    shift = np.array([0.3, -0.7, 0.2])
    moved, _ = g.pour_point_offset(track @ Rz.T + shift, cup @ Rz.T + shift)
    np.testing.assert_allclose(moved, g.pour_point_offset(track, cup)[0], atol=1e-9)


def test_correct_pour_point_round_trip_keeps_the_start_and_the_tilt(rng):
    bottle, cup = _bottle(rng), _cup(rng)
    track = _pour(bottle, _world([0.02, 0.015, 0.07]))
    goal = np.array([-0.015, 0.0, 0.04])
    fixed = g.correct_pour_point(track, cup, goal, hold_from_tilt_deg=None)  # the deepest tilt's frame only
    got, k = g.pour_point_offset(fixed, cup)
    np.testing.assert_allclose(got, goal, atol=1e-9)
    assert k == 30
    np.testing.assert_allclose(fixed[0], track[0], atol=1e-12)  # starts where it was observed
    shift = fixed - track
    np.testing.assert_allclose(shift[30:], np.repeat(shift[30:31], len(track) - 30, axis=0), atol=1e-12)  # held after
    assert np.all(np.diff(np.linalg.norm(shift[:31, 0], axis=1)) >= -1e-12)  # ramps in monotonically
    # a rigid shift per frame: the rotation of every frame is unchanged
    R0, _ = g.kabsch_batch(np.repeat(track[:1], len(track), 0), track)
    R1, _ = g.kabsch_batch(np.repeat(fixed[:1], len(track), 0), fixed)
    np.testing.assert_allclose(R1, R0, atol=1e-9)


def test_correct_pour_point_components(rng):
    bottle, cup = _bottle(rng), _cup(rng)
    start = np.array([0.02, 0.015, 0.07])
    track = _pour(bottle, _world(start))
    got, _ = g.pour_point_offset(g.correct_pour_point(track, cup, [0.0, 0.0, 0.0], components=(False, True, False)), cup)
    np.testing.assert_allclose(got, [start[0], 0.0, start[2]], atol=1e-9)


def test_a_track_that_never_tilts_is_left_alone(rng):
    bottle, cup = _bottle(rng), _cup(rng)
    still = np.repeat(bottle[None], 10, axis=0)
    np.testing.assert_allclose(g.correct_pour_point(still, cup, [0.0, 0.0, 0.05]), still)


def test_pour_point_bad_input(rng):
    bottle, cup = _bottle(rng), _cup(rng)
    lying = bottle @ Rotation.from_euler("x", 80, degrees=True).as_matrix().T
    with pytest.raises(GeometryError, match="upright"):
        g.opening_point(lying)
    track = _pour(bottle, _world([0.0, 0.0, 0.04]))
    with pytest.raises(GeometryError, match="goal_offset_m"):
        g.correct_pour_point(track, cup, [0.0, 0.0])
    with pytest.raises(GeometryError, match="components"):
        g.correct_pour_point(track, cup, [0.0, 0.0, 0.0], components=(True,))
    with pytest.raises(GeometryError, match="target's axis"):
        g.pour_point_offset(track - np.array([0.25, 0.05, 0.0]), cup)
    with pytest.raises(GeometryError, match="non-finite"):
        g.pour_point_offset(np.full_like(track, np.nan), cup)


def test_feature_stats_keep_the_pour_point_through_dict_and_distance():
    rng = np.random.default_rng(3)
    feats = rng.normal(size=(6, 3))
    pour = rng.normal(scale=0.01, size=(6, 3))
    stats = g.fit_feature_stats({"pour": feats, "place": feats + 1}, {"pour": rng.uniform(0.1, 0.3, 6),
                                                                       "place": rng.uniform(0.1, 0.3, 6)},
                                {"pour": pour})
    s = stats["pour"]
    np.testing.assert_allclose(s.pour_point_mean, pour.mean(axis=0))
    np.testing.assert_allclose(s.pour_point_cov, np.cov(pour, rowvar=False))
    assert stats["place"].pour_point_mean is None
    back = g.FeatureStats.from_dict(s.to_dict())
    np.testing.assert_allclose(back.pour_point_mean, s.pour_point_mean)
    np.testing.assert_allclose(s.at_initial_distance(0.2).pour_point_mean, s.pour_point_mean)
    with pytest.raises(GeometryError, match="at least 2 pour points"):
        g.fit_feature_stats({"pour": feats}, None, {"pour": pour[:1]})


def test_the_opening_is_held_at_the_goal_while_it_pours(rng):
    """A pour that drifts 5 cm across the cup while tilted past 90 degrees is held over the goal on
    every frame that pours (its height at the deepest tilt); the frames before ramp in, those
    after keep the last shift."""
    bottle, cup = _bottle(rng), _cup(rng)
    track = _pour(bottle, _world([0.0, 0.0, 0.05]), tilt_deg=125.0, T=60, k_tilt=20)
    _, tilt = g.opening_offsets(track, cup)
    pouring = np.nonzero(tilt >= g.FLOW_TILT_DEG)[0]
    u = -np.array([0.25, 0.05]) / np.linalg.norm([0.25, 0.05])
    drift = np.zeros((len(track), 3))
    drift[pouring, :2] = np.linspace(0.0, 0.05, len(pouring))[:, None] * u
    drift[pouring[-1] + 1:, :2] = 0.05 * u
    drifting = track + drift[:, None, :]
    goal = np.array([-0.012, 0.0, 0.035])
    held = g.correct_pour_point(drifting, cup, goal)
    got, _ = g.opening_offsets(held, cup)
    np.testing.assert_allclose(got[pouring, :2], np.repeat(goal[None, :2], len(pouring), axis=0), atol=1e-9)
    np.testing.assert_allclose(g.pour_point_offset(held, cup)[0], goal, atol=1e-9)  # the height: at the deepest tilt
    np.testing.assert_allclose(held[0], drifting[0], atol=1e-12)
    shift = (held - drifting)[:, 0]
    np.testing.assert_allclose(shift[pouring[-1]:], np.repeat(shift[pouring[-1]:pouring[-1] + 1], len(track) - pouring[-1], 0),
                               atol=1e-12)
    # the deepest tilt alone (the frame of the deepest tilt at the goal, the rest moved rigidly with it)
    once = g.correct_pour_point(drifting, cup, goal, hold_from_tilt_deg=None)
    got_once, k = g.pour_point_offset(once, cup)
    np.testing.assert_allclose(got_once, goal, atol=1e-9)
    spread = g.opening_offsets(once, cup)[0][pouring, 0]
    assert spread.max() - spread.min() > 0.04  # still drifts across the cup


def test_check_pourable_names_what_keeps_the_pour_point_from_being_read(rng):
    bottle, cup = _bottle(rng), _cup(rng)
    g.check_pourable(bottle, cup)
    with pytest.raises(GeometryError, match="upright"):
        g.check_pourable(bottle @ Rotation.from_euler("x", 80, degrees=True).as_matrix().T, cup)
    with pytest.raises(GeometryError, match="target's axis"):
        g.check_pourable(bottle - np.array([0.25, 0.05, 0.0]), cup)
