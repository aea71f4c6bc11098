"""Grid, configurations, object variants, grading classes and fault detection."""

import numpy as np
import pytest

from gym_pour import PourEnvError, grading, scene
from gym_pour.transforms import make_T


def test_grid_matches_thesis_5_2():
    g = scene.GRID_POSITIONS_M
    assert set(g) == {"A1", "B1", "C1", "A2", "B2", "C2"}
    np.testing.assert_allclose(g["B1"], [0.32, 0.0])  # B on the base axis, B1 32 cm away
    np.testing.assert_allclose(g["B2"] - g["B1"], [0.20, 0.0])
    np.testing.assert_allclose(g["A1"] - g["B1"], [0.0, 0.20])
    np.testing.assert_allclose(g["C1"] - g["B1"], [0.0, -0.20])


def test_24_configurations_by_name_and_index():
    names = scene.configuration_names()
    assert len(names) == 24 == len(set(names))
    for i, n in enumerate(names):
        c = scene.get_configuration(n)
        assert c.index == i and scene.get_configuration(i).name == n
        b, cup = n.split("->")
        assert b != cup and b[0] != cup[0]  # different position, different column
    assert "A1->A2" not in names and "B1->B1" not in names
    assert scene.get_configuration("a1-c1").name == "A1->C1"
    assert scene.get_configuration("A1->C1").grasp_side == "left"
    assert scene.get_configuration("C2->B1").grasp_side == "right"


@pytest.mark.parametrize("bad", ["A1->A2", "D1->A1", "", 24, -1, 3.0])
def test_unknown_configuration_lists_valid(bad):
    with pytest.raises(PourEnvError, match="A1->B1"):
        scene.get_configuration(bad)


def test_unknown_variants_list_valid():
    with pytest.raises(PourEnvError, match="yellow"):
        scene.cup_spec("blue")
    with pytest.raises(PourEnvError, match="tall"):
        scene.bottle_spec("short")


def test_variants_have_thesis_dimensions():
    cups = scene.CUP_VARIANTS
    assert {k: round(2 * v.inner_radius_rim_m, 4) for k, v in cups.items()} == {
        "original": 0.10, "white": 0.085, "green": 0.085, "yellow": 0.072}
    assert cups["green"].height_m != cups["white"].height_m
    b = scene.BOTTLE_VARIANTS
    assert (b["original"].height_m, 2 * b["original"].opening_radius_m) == (0.20, 0.035)
    assert (b["tall"].height_m, 2 * b["tall"].opening_radius_m) == (0.245, 0.028)


CUP = scene.cup_spec("original")
BOTTLE = scene.bottle_spec("original")
T_CUP = make_T(np.eye(3), [0.52, -0.2, 0.0])
T_BOTTLE = make_T(np.eye(3), [0.32, 0.2, 0.0])


def _points_in_cup(n, rng):
    r = rng.uniform(0, CUP.inner_radius_rim_m - 0.006, n)
    th = rng.uniform(0, 2 * np.pi, n)
    z = rng.uniform(0.012, 0.05, n)
    return np.stack([0.52 + r * np.cos(th), -0.2 + r * np.sin(th), z], axis=1)


def _grade(points):
    counts = grading.count_grains(points, T_CUP, CUP, T_BOTTLE, BOTTLE)
    return counts, grading.outcome(counts)


def test_grading_classes_on_constructed_states():
    rng = np.random.default_rng(0)
    cup_pts = _points_in_cup(60, rng)
    table = np.array([[0.7, 0.0, 0.005]])
    in_bottle = np.array([[0.32, 0.2, 0.03]])
    assert _grade(cup_pts)[1] == "perfect"
    c, o = _grade(np.vstack([cup_pts[:57], np.repeat(table, 3, 0)]))  # 5 % spilled
    assert (c["in_cup"], c["spilled"], o) == (57, 3, "near")
    c, o = _grade(np.vstack([cup_pts[:54], np.repeat(table, 6, 0)]))  # 10 % spilled
    assert o == "fail"
    c, o = _grade(np.vstack([cup_pts[:20], np.repeat(in_bottle, 40, 0)]))  # most stayed in the bottle
    assert (c["in_bottle"], o) == (40, "fail")
    assert _grade(np.repeat(in_bottle, 60, 0))[1] == "none"
    assert _grade(np.repeat(table, 60, 0))[1] == "none"
    # on the floor, just outside the rim, above the rim + 1 cm: all spilled
    outside = np.array([[0.52, -0.2 + CUP.outer_radius_m + 0.01, 0.04], [0.52, -0.2, CUP.height_m + 0.02],
                        [1.0, 0.0, scene.FLOOR_Z_M + 0.005]])
    assert _grade(outside)[0]["spilled"] == 3
    assert grading.is_success("near") and not grading.is_success("fail")


def _monitor():
    return grading.FaultMonitor(CUP, BOTTLE, scene.TABLE_HALF_EXTENT_M, scene.TABLE_CENTER_XY_M, scene.FLOOR_Z_M)


def test_fault_monitor_detects_wall_tunnelling_and_nan():
    mon = _monitor()
    inside = np.array([[0.52, -0.2, 0.03], [0.32, 0.2, 0.03]])
    assert mon.check(inside, T_CUP, T_BOTTLE) == ""
    through = inside.copy()
    through[0, 1] += CUP.outer_radius_m + 0.01  # out of the cup wall, below the rim
    assert mon.check(through, T_CUP, T_BOTTLE).startswith("grain_through_cup_wall")
    mon = _monitor()
    mon.check(inside, T_CUP, T_BOTTLE)
    through = inside.copy()
    through[1, 0] += BOTTLE.body_outer_radius_m + 0.01
    assert mon.check(through, T_CUP, T_BOTTLE).startswith("grain_through_bottle_wall")
    mon = _monitor()
    assert mon.check(np.array([[0.6, 0.0, -0.03]]), T_CUP, T_BOTTLE).startswith("grain_through_table")
    mon = _monitor()
    assert mon.check(np.array([[np.nan, 0.0, 0.1]]), T_CUP, T_BOTTLE) == "nan_state"
    # a grain poured over the rim is no fault
    mon = _monitor()
    mon.check(np.array([[0.52, -0.2, 0.2]]), T_CUP, T_BOTTLE)
    assert mon.check(np.array([[0.52, -0.2, 0.03]]), T_CUP, T_BOTTLE) == ""


def test_fault_monitor_follows_grains_across_checks():
    """Through the wall over several checks is a fault; out by the opening and down the outside is not."""
    c = T_CUP[:3, 3]
    rim, r_out = CUP.height_m, CUP.inner_radius_rim_m + CUP.wall_m
    slow = [c + [0.0, 0.0, 0.04], c + [CUP.inner_radius_rim_m + 0.002, 0, 0.04], c + [r_out + 0.002, 0, 0.04],
            c + [r_out + 0.007, 0, 0.04]]  # inside, in the wall, just outside it, clear of it
    mon = _monitor()
    out = [mon.check(p[None], T_CUP, T_BOTTLE) for p in slow]
    assert out[:3] == ["", "", ""] and out[3] == "grain_through_cup_wall:0", out
    legit = [c + [0.0, 0.0, 0.04], c + [0.0, 0.0, rim - 0.006], c + [0.02, 0.0, rim + 0.01],
             c + [r_out + 0.01, 0.0, rim + 0.005], c + [r_out + 0.01, 0.0, 0.04], c + [r_out + 0.01, 0.0, 0.005]]
    mon = _monitor()
    assert [mon.check(p[None], T_CUP, T_BOTTLE) for p in legit] == [""] * 6  # up, over the rim, down outside
    # back in, then through the bottom of a lifted bottle
    T_up = T_BOTTLE.copy()
    T_up[2, 3] = 0.2
    b = T_up[:3, 3]
    mon = _monitor()
    assert mon.check((b + [0.0, 0.0, 0.03])[None], T_CUP, T_up) == ""
    assert mon.check((b + [0.0, 0.0, -0.01])[None], T_CUP, T_up) == "grain_through_bottle_wall:0"


def test_grain_start_lattice_fits_in_bottle():
    for spec in scene.BOTTLE_VARIANTS.values():
        pts = scene.grain_start_positions_bottle(spec, 60, np.random.default_rng(1))
        assert pts.shape == (60, 3)
        assert grading.in_bottle_mask(pts, np.eye(4), spec).all()
        d = np.linalg.norm(pts[:, None] - pts[None], axis=2) + np.eye(60)
        assert d.min() > 2 * scene.GRAIN_RADIUS_M
