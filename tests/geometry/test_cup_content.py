"""The grains in the cup from a camera's depth points (geometry/cup_content.py): known answers on
synthetic frames, the floor's pixels, what hides the cup, and bad input."""

import math

import numpy as np
import pytest

from lerobot_particle.geometry import (
    GeometryError,
    cup_floor,
    fill_volume,
    fit_grains_calibration,
    grains_from_calibration,
    grains_from_volume,
)

FLOOR_Z, RIM_Z, R_IN, R_OUT = 0.006, 0.09, 0.05, 0.056


def _cup_cloud(n=64):
    """The near half of the cup's outer wall, as a camera in front of it sees it (m)."""
    a = np.linspace(-np.pi / 2, np.pi / 2, n // 4)
    z = np.linspace(0.0, RIM_Z, 4)
    return np.array([[R_OUT * np.cos(t), R_OUT * np.sin(t), h] for t in a for h in z])


def _frame(height_of=lambda x, y: 0.0, side=0.12, step=0.002):
    """One depth point per pixel of a camera straight above: the table (z 0), the cup's floor raised by
    ``height_of``, the wall's top at the rim."""
    g = np.arange(-side / 2, side / 2, step)
    x, y = np.meshgrid(g, g)
    r = np.hypot(x, y)
    z = np.where(r < R_IN, FLOOR_Z + np.vectorize(height_of)(x, y), np.where(r < R_OUT, RIM_Z, 0.0))
    return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)


def test_an_empty_cup_holds_nothing_and_its_floor_is_found():
    floor = cup_floor(_cup_cloud(), _frame())
    assert floor.floor_z_m == pytest.approx(FLOOR_Z)
    assert floor.rim_z_m == pytest.approx(RIM_Z, abs=1e-3)
    np.testing.assert_allclose(floor.centre_xy_m, [0.0, 0.0], atol=1e-6)
    assert floor.area_m2 == pytest.approx(math.pi * R_IN ** 2, rel=0.1)
    volume, n = fill_volume(_frame(), floor)
    assert volume == pytest.approx(0.0, abs=1e-12) and n == floor.pixels.sum()


def test_a_flat_layer_gives_its_volume():
    floor = cup_floor(_cup_cloud(), _frame())
    volume, _ = fill_volume(_frame(lambda x, y: 0.01), floor)
    assert volume == pytest.approx(floor.area_m2 * 0.01, rel=1e-6)
    # n = φ V / v_grain
    assert grains_from_volume(volume, 0.005, 0.6) == pytest.approx(0.6 * volume / (4 / 3 * math.pi * 0.005 ** 3))


def test_a_hidden_strip_along_the_wall_is_stood_for_by_the_rest_of_its_ring():
    """Grains along the whole wall (a ring 1 cm high, 1 cm wide); the camera loses a strip of it."""
    floor = cup_floor(_cup_cloud(), _frame())
    ring = _frame(lambda x, y: 0.01 if np.hypot(x, y) > R_IN - 0.01 else 0.0)
    seen, _ = fill_volume(ring, floor)
    hidden = ring.copy()
    hidden[(hidden[:, 0] > 0.03) & (np.hypot(hidden[:, 0], hidden[:, 1]) < R_IN)] = np.nan
    part, _ = fill_volume(hidden, floor)
    assert part == pytest.approx(seen, rel=0.05)


def test_the_bottle_above_the_rim_does_not_count_and_a_hidden_cup_is_nan():
    floor = cup_floor(_cup_cloud(), _frame())
    layer = _frame(lambda x, y: 0.01)
    covered = layer.copy()
    covered[covered[:, 0] > 0.0, 2] = 0.2  # the bottle's body over half of the cup
    assert fill_volume(covered, floor)[0] == pytest.approx(fill_volume(layer, floor)[0], rel=1e-6)
    everything = layer.copy()
    everything[:, 2] = 0.2
    volume, n = fill_volume(everything, floor)
    assert math.isnan(volume) and n == 0


def test_the_calibration_is_read_along_its_pieces_and_straight_on_past_its_last_knot():
    v = 4 / 3 * math.pi * 0.005 ** 3  # one grain's volume (m³)
    knots, grains = (40.0, 80.0, 120.0), (20.0, 50.0, 100.0)
    assert grains_from_calibration(0.0, 0.005, knots, grains) == pytest.approx(0.0, abs=1e-12)
    assert grains_from_calibration(20 * v, 0.005, knots, grains) == pytest.approx(10.0)  # the first piece, from (0, 0)
    assert grains_from_calibration(60 * v, 0.005, knots, grains) == pytest.approx(35.0)
    assert grains_from_calibration(80 * v, 0.005, knots, grains) == pytest.approx(50.0)
    assert grains_from_calibration(160 * v, 0.005, knots, grains) == pytest.approx(150.0)  # on along the last piece
    assert grains_from_calibration(-4 * v, 0.005, knots, grains) == pytest.approx(-2.0)  # depth noise below the floor
    # one knot on the packing line: the calibration reads as the packing form with no slope
    assert grains_from_calibration(33 * v, 0.005, (100.0,), (60.0,)) == pytest.approx(grains_from_volume(33 * v, 0.005, 0.6))


def test_the_calibration_fitted_to_counts_on_a_known_line_finds_that_line_and_never_falls():
    knots = (40.0, 80.0, 120.0)
    x = np.linspace(5.0, 150.0, 40)
    truth = [grains_from_calibration(v * 4 / 3 * math.pi * 0.005 ** 3, 0.005, knots, (20.0, 60.0, 90.0)) for v in x]
    np.testing.assert_allclose(fit_grains_calibration(x, truth, knots), [20.0, 60.0, 90.0], atol=1e-6)
    noisy = np.array(truth) + np.random.default_rng(0).normal(0.0, 0.5, len(x))
    assert np.diff(fit_grains_calibration(x, noisy, (40.0, 41.0, 120.0))).min() >= 0.0
    with pytest.raises(GeometryError, match="knots rising"):
        fit_grains_calibration(x, truth, (40.0, 30.0))


def test_bad_input_is_a_typed_error():
    floor = cup_floor(_cup_cloud(), _frame())
    with pytest.raises(GeometryError, match="same camera"):
        fill_volume(_frame()[:-1], floor)
    with pytest.raises(GeometryError, match=r"\(H\*W, 3\)"):
        fill_volume(np.zeros((5, 2)), floor)
    with pytest.raises(GeometryError, match="does not see into the cup"):
        cup_floor(_cup_cloud(), _frame() + [1.0, 0.0, 0.0])
    with pytest.raises(GeometryError, match="packing"):
        grains_from_volume(1e-5, 0.005, 0.0)
    with pytest.raises(GeometryError, match="packing_slope"):
        grains_from_volume(1e-5, 0.005, 0.6, float("nan"))
    with pytest.raises(GeometryError, match="grain_radius_m"):
        grains_from_volume(1e-5, -1.0, 0.6)
    with pytest.raises(GeometryError, match="as many finite grain counts"):
        grains_from_calibration(1e-5, 0.005, (40.0, 80.0), (20.0,))
    with pytest.raises(GeometryError, match="never fall"):
        grains_from_calibration(1e-5, 0.005, (40.0, 30.0), (20.0, 30.0))
    with pytest.raises(GeometryError, match="never fall"):
        grains_from_calibration(1e-5, 0.005, (40.0, 80.0), (20.0, 10.0))
