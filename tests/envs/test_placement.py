"""Table placements: both objects anywhere on the table, under the distance rules; the held-out corner
is never touched by a "table" draw and always holds the cup of a "table_held_out" draw."""

import gymnasium as gym
import numpy as np
import pytest

from gym_pour import PourEnvError, placement, scene


def test_table_draws_obey_the_region_the_distances_and_the_held_out_corner():
    rng = np.random.default_rng(0)
    for kind in ("table", "table_held_out"):
        for _ in range(400):
            cup, bottle = placement.draw_table_placement(rng, kind)
            assert placement.in_region(cup, placement.TABLE_REGION_M) and placement.in_region(bottle, placement.TABLE_REGION_M)
            assert placement.MIN_DISTANCE_M <= np.linalg.norm(cup - bottle) <= placement.MAX_DISTANCE_M
            held = placement.in_region(cup, placement.HELD_OUT_REGION_M)
            if kind == "table":
                assert not held and not placement.in_region(bottle, placement.HELD_OUT_REGION_M)
            else:
                assert held


def test_table_draws_cover_the_region_beyond_the_grid():
    rng = np.random.default_rng(1)
    pts = np.array([p for _ in range(500) for p in placement.draw_table_placement(rng, "table")])
    x0, x1, y0, y1 = placement.TABLE_REGION_M
    # objects reach within 3 cm of every edge of the region, not just the grid's 20 cm span
    assert pts[:, 0].min() < x0 + 0.03 and pts[:, 0].max() > x1 - 0.03
    assert pts[:, 1].min() < y0 + 0.03 and pts[:, 1].max() > y1 - 0.03


def test_grasp_side_follows_the_pour_direction_as_on_the_grid():
    for config in scene.CONFIGURATIONS:
        free = placement.TablePlacement(tuple(config.bottle_xy_m), tuple(config.cup_xy_m))
        assert free.grasp_side == config.grasp_side, config.name


def test_a_table_reset_places_the_objects_where_it_says_and_is_seeded():
    env = gym.make("gym_pour/PourHuman-v0", n_grains=4, obs_every=0, image_size=(16, 20), placement="table").unwrapped
    _, info = env.reset(seed=5)
    assert info["configuration"] == placement.TABLE_CONFIGURATION
    b, c = np.array(info["placement"]["bottle_xy_m"]), np.array(info["placement"]["cup_xy_m"])
    np.testing.assert_allclose(info["T_world_bottle"][:2, 3], b, atol=2e-3)
    np.testing.assert_allclose(info["T_world_cup"][:2, 3], c, atol=2e-3)
    _, again = env.reset(seed=5)
    assert again["placement"] == info["placement"]
    _, grid = env.reset(seed=5, options={"placement": "grid", "configuration": "A1->C1"})  # back on the grid
    assert grid["configuration"] == "A1->C1"
    np.testing.assert_allclose(grid["placement"]["cup_xy_m"], scene.GRID_POSITIONS_M["C1"], atol=0.003)
    env.close()


@pytest.mark.parametrize("bad", ["anywhere", 3, None])
def test_an_unknown_placement_is_one_clear_error(bad):
    with pytest.raises(PourEnvError, match="placement=.*'grid', 'table', 'table_held_out'"):
        gym.make("gym_pour/PourHuman-v0", placement=bad)
    with pytest.raises(PourEnvError, match="not a table placement"):
        placement.draw_table_placement(np.random.default_rng(0), "grid")
