"""The full task's grasp from the observed clouds (planning/grasp.py): known answers and invariances."""

import math

import numpy as np
import pytest

from lerobot_particle.geometry import GeometryError
from lerobot_particle.planning import grasp as g


def _half_cylinder(centre_xy, radius, height, n=200, seed=0, noise=0.0005, facing=(1.0, 0.0)):
    """Points on the half of a cylinder's surface a camera at `facing` (xy direction) sees."""
    rng = np.random.default_rng(seed)
    phi0 = math.atan2(facing[1], facing[0])
    phi = phi0 + rng.uniform(-math.pi / 2, math.pi / 2, n)
    z = rng.uniform(0.0, height, n)
    p = np.stack([centre_xy[0] + radius * np.cos(phi), centre_xy[1] + radius * np.sin(phi), z], axis=1)
    return p + rng.normal(0.0, noise, p.shape)


def test_standing_bottle_finds_the_axis_behind_the_visible_surface():
    pts = _half_cylinder((0.32, 0.2), 0.036, 0.2)
    b = g.standing_bottle(pts)
    assert np.linalg.norm(b.base_m[:2] - [0.32, 0.2]) < 0.003  # the centroid would be 2.3 cm in front
    assert np.linalg.norm(pts[:, :2].mean(0) - [0.32, 0.2]) > 0.015
    assert b.height_m == pytest.approx(0.2, abs=0.01) and b.radius_m == pytest.approx(0.036, abs=0.003)
    assert b.grasp_point_m[2] == pytest.approx(g.GRASP_HEIGHT_FRACTION * b.height_m)


def test_standing_bottle_is_translation_equivariant():
    pts = _half_cylinder((0.32, 0.2), 0.036, 0.2)
    a, b = g.standing_bottle(pts), g.standing_bottle(pts + [0.1, -0.3, 0.0])
    np.testing.assert_allclose(b.base_m - a.base_m, [0.1, -0.3, 0.0], atol=1e-9)


@pytest.mark.parametrize("bad", [np.zeros((3, 3)), np.full((10, 3), np.nan), np.zeros((10, 2))])
def test_standing_bottle_rejects_bad_clouds(bad):
    with pytest.raises(GeometryError, match="bottle cloud"):
        g.standing_bottle(bad)


def test_flat_cloud_is_no_standing_bottle():
    with pytest.raises(GeometryError, match="taller"):
        g.standing_bottle(_half_cylinder((0.3, 0.0), 0.03, 0.01))


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2, -2.0])
@pytest.mark.parametrize("down", [True, False])
def test_grasp_pose_is_a_horizontal_approach_onto_the_axis(yaw, down):
    b = g.StandingBottle(np.array([0.3, 0.1, 0.0]), 0.2, 0.036)
    T = g.grasp_pose(b, yaw, down)
    R = T[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 2], [math.cos(yaw), math.sin(yaw), 0.0], atol=1e-12)  # the approach
    assert R[2, 1] == pytest.approx(0.0, abs=1e-12)  # the fingers close horizontally
    assert R[2, 0] == pytest.approx(-1.0 if down else 1.0)
    np.testing.assert_allclose(T[:3, 3], b.grasp_point_m)


def test_preferred_yaw_follows_the_arms_rules():
    b = g.StandingBottle(np.array([0.32, 0.2, 0.0]), 0.2, 0.036)
    assert g.preferred_yaw("side", b, [0.32, -0.2, 0.0]) == (-math.pi / 2, True)  # hand on the side away from the cup
    assert g.preferred_yaw("side", b, [0.52, 0.4, 0.0]) == (math.pi / 2, False)
    assert g.preferred_yaw("behind", b, [0.32, -0.2, 0.0]) == (0.0, True)
    with pytest.raises(GeometryError, match="grasp style"):
        g.preferred_yaw("above", b, [0.0, 0.0, 0.0])


def test_cup_clear_and_choose_grasp_skip_a_blocked_approach():
    b = g.StandingBottle(np.array([0.32, 0.0, 0.0]), 0.2, 0.036)
    T = g.grasp_pose(b, 0.0, True)  # the hand comes from -x
    cup_behind = _half_cylinder((0.22, 0.0), 0.05, 0.09) + [0, 0, 0.0]
    assert not g.cup_clear(T, cup_behind, b.radius_m)
    assert g.cup_clear(T, cup_behind + [0.0, 0.4, 0.0], b.radius_m)
    choice = g.choose_grasp(b, cup_behind, "behind", 0.1, _pose([0.5, 0.0, 0.4]))
    assert choice.tried and choice.tried[0][1] == "cup" and g.cup_clear(choice.T_world_tcp, cup_behind, b.radius_m)
    assert abs(choice.yaw_rad) >= math.radians(40)  # the approaches near the cup's side were dropped
    with pytest.raises(GeometryError, match="no grasp"):
        g.choose_grasp(b, cup_behind, "behind", 0.1, _pose([0.5, 0.0, 0.4]), reachable=lambda path: False)
    fallback = g.choose_grasp(b, cup_behind, "behind", 0.1, _pose([0.5, 0.0, 0.4]), reachable=lambda path: False,
                              strict=False)
    assert not fallback.feasible and fallback.yaw_rad == 0.0 and len(fallback.tried) == len(g.YAW_OFFSETS_RAD)
    assert fallback.as_dict()["feasible"] is False


def test_grasp_candidates_come_in_the_order_of_preference_and_stop_at_the_limit():
    b = g.StandingBottle(np.array([0.32, 0.0, 0.0]), 0.2, 0.036)
    cup_behind = _half_cylinder((0.22, 0.0), 0.05, 0.09)
    found, dropped = g.grasp_candidates(b, cup_behind, "behind", 0.1, _pose([0.5, 0.0, 0.4]))
    first = g.choose_grasp(b, cup_behind, "behind", 0.1, _pose([0.5, 0.0, 0.4]))
    assert found[0].yaw_rad == first.yaw_rad and found[0].tried == first.tried
    offsets = [y for y in g.YAW_OFFSETS_RAD if not any(math.isclose(math.degrees(y), d) for d, _ in dropped)]
    np.testing.assert_allclose([c.yaw_rad for c in found], offsets)  # every other yaw, in YAW_OFFSETS_RAD's order
    assert len(found) + len(dropped) == len(g.YAW_OFFSETS_RAD) and all(why == "cup" for _, why in dropped)
    def index(yaw_rad):
        return int(np.argmin(np.abs(np.array(g.YAW_OFFSETS_RAD) - yaw_rad)))

    for c in found:
        assert g.cup_clear(c.T_world_tcp, cup_behind, b.radius_m)
        assert len(c.tried) == sum(1 for d, _ in dropped if index(math.radians(d)) < index(c.yaw_rad))
    two, _ = g.grasp_candidates(b, cup_behind, "behind", 0.1, _pose([0.5, 0.0, 0.4]), limit=2)
    assert [c.yaw_rad for c in two] == [c.yaw_rad for c in found[:2]]
    assert found[1].as_dict()["previews"] == []


def test_the_standing_bottles_body_is_its_fitted_cylinder_below_the_shoulder():
    b = g.StandingBottle(np.array([0.32, 0.1, 0.0]), 0.2, 0.036)
    P = b.body_points_m
    np.testing.assert_allclose(np.linalg.norm(P[:, :2] - b.base_m[:2], axis=1), b.radius_m)
    assert P[:, 2].min() == pytest.approx(0.0) and P[:, 2].max() == pytest.approx(g.BODY_FRACTION * 0.2)


def _pose(p):
    T = np.eye(4)
    T[:3, 3] = p
    return T


def test_approach_path_ends_on_the_grasp_and_comes_in_straight():
    b = g.StandingBottle(np.array([0.32, 0.2, 0.0]), 0.2, 0.036)
    T = g.grasp_pose(b, -math.pi / 2, True)
    path = g.approach_path(_pose([0.48, 0.0, 0.41]), T, 0.2, 0.1)
    np.testing.assert_allclose(path[-1], T, atol=1e-12)
    assert len(path) == round(sum(g.APPROACH_S) / 0.1)
    last = path[-round(g.APPROACH_S[2] / 0.1):]  # the way in: along the approach axis only
    offsets = last[:, :3, 3] - T[:3, 3]
    np.testing.assert_allclose(np.cross(offsets, T[:3, 2]), 0.0, atol=1e-9)
    assert path[round(g.APPROACH_S[0] / 0.1) - 1][2, 3] >= 0.2 + g.PRE_GRASP_CLEAR_TOP_M - 1e-9  # over the bottle


def test_set_down_pose_is_upright_on_the_table_with_the_yaw_kept():
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("zx", [0.7, 0.2]).as_matrix()
    T[:3, 3] = [0.3, 0.1, 0.04]
    down = g.set_down_pose(T, 0.0)
    np.testing.assert_allclose(down[:3, 2], [0, 0, 1])
    np.testing.assert_allclose(down[:3, 3], [0.3, 0.1, g.PLACE_HEIGHT_M])
    assert math.atan2(down[1, 0], down[0, 0]) == pytest.approx(0.7, abs=0.05)


def test_retreats_go_up_then_back_out_or_up_only():
    T = g.grasp_pose(g.StandingBottle(np.array([0.4, -0.1, 0.0]), 0.2, 0.036), 0.0, True)
    first, up_only = g.retreat_paths(T, 0.1)
    np.testing.assert_allclose(g.retreat_path(T, 0.1), first)
    top = T.copy()
    top[2, 3] += g.RETREAT_UP_M
    np.testing.assert_allclose(up_only[-1], top, atol=1e-12)
    back = top.copy()
    back[:3, 3] -= g.PRE_GRASP_BACK_M * T[:3, 2]
    np.testing.assert_allclose(first[-1], back, atol=1e-12)
    assert len(first) == round(sum(g.RETREAT_S) / 0.1) and len(up_only) == round(g.RETREAT_S[0] / 0.1)
    # the orientation is kept throughout: the open fingers rise straight off the bottle
    np.testing.assert_allclose(up_only[:, :3, :3], np.repeat(T[None, :3, :3], len(up_only), axis=0), atol=1e-9)


def test_a_chained_stage_starts_upright_only_within_the_tilt_limit():
    from scipy.spatial.transform import Rotation

    from lerobot_particle.planning.planner import UPRIGHT_START_MAX_TILT_DEG, starts_upright

    D = np.eye(4)
    assert starts_upright(D)
    D[:3, :3] = Rotation.from_euler("zx", [1.0, UPRIGHT_START_MAX_TILT_DEG - 1], degrees=True).as_matrix()
    assert starts_upright(D)
    D[:3, :3] = Rotation.from_euler("x", 130.0, degrees=True).as_matrix()  # the place after a pour
    assert not starts_upright(D)
