"""What stands in the way: the obstacle's shape and pose, the scene cloud that shows it, the contacts
the env counts, and the human who detours round it."""

import gymnasium as gym
import numpy as np
import pytest

from gym_pour import PourEnvError, obstacles, scene
from gym_pour.human import HUMAN_OBSTACLE_MARGIN_M, obstacle_clearance, plan_around_obstacle, plan_human_demo

BOTTLE, CUP = scene.bottle_spec("original"), scene.cup_spec("original")


def _pose(kind, name="A1->C1", seed=0):
    c = scene.get_configuration(name)
    return c, obstacles.obstacle_pose(kind, c.bottle_xy_m, c.cup_xy_m, BOTTLE.body_outer_radius_m, CUP.outer_radius_m,
                                      np.random.default_rng(seed))


def test_signed_distance_known_answers():
    _, box = _pose("box")
    top = box.centre_m + [0.0, 0.0, obstacles.BOX_HALF_M[2]]
    assert obstacles.signed_distance(box, top + [0, 0, 0.03]) == pytest.approx(0.03)
    assert obstacles.signed_distance(box, box.centre_m) == pytest.approx(-min(obstacles.BOX_HALF_M))
    _, other = _pose("bottle")
    side = other.centre_m + [obstacles.SECOND_BOTTLE_RADIUS_M + 0.01, 0.0, 0.0]
    assert obstacles.signed_distance(other, side) == pytest.approx(0.01)


def test_obstacles_stand_where_they_are_said_to():
    c, box = _pose("box", "A1->B1")
    # between the walls: as far from the bottle's as from the cup's
    to_bottle = np.linalg.norm(box.centre_m[:2] - c.bottle_xy_m) - obstacles.BOX_HALF_M[0] - BOTTLE.body_outer_radius_m
    to_cup = np.linalg.norm(box.centre_m[:2] - c.cup_xy_m) - obstacles.BOX_HALF_M[0] - CUP.outer_radius_m
    assert to_bottle == pytest.approx(to_cup) and to_bottle > 0.02
    _, other = _pose("bottle", "A1->B1")
    gap = np.linalg.norm(other.centre_m[:2] - c.cup_xy_m) - CUP.outer_radius_m - obstacles.SECOND_BOTTLE_RADIUS_M
    assert gap == pytest.approx(obstacles.SECOND_BOTTLE_GAP_M)
    _, shelf = _pose("shelf", "A1->B1")
    assert shelf.centre_m[2] - obstacles.SHELF_HALF_THICKNESS_M == pytest.approx(obstacles.SHELF_HEIGHT_M)
    assert np.linalg.norm(shelf.centre_m[:2]) > np.linalg.norm(box.centre_m[:2])  # it reaches away from the robot


@pytest.mark.parametrize("kind", obstacles.OBSTACLES)
def test_the_human_detours_round_every_obstacle(kind):
    for name in ("A1->B1", "A2->C1"):
        c, pose = _pose(kind, name)
        demo = plan_around_obstacle(pose, [*c.bottle_xy_m, 0.0005], [*c.cup_xy_m, 0.0], BOTTLE, CUP, np.random.default_rng(1))
        assert obstacle_clearance(demo, pose, BOTTLE) >= HUMAN_OBSTACLE_MARGIN_M
    if kind != "bottle":  # the usual motion goes through the box and into the shelf; beside the cup it is clear
        plain = plan_human_demo([*c.bottle_xy_m, 0.0005], [*c.cup_xy_m, 0.0], BOTTLE, CUP, np.random.default_rng(1))
        assert obstacle_clearance(plain, pose, BOTTLE) < HUMAN_OBSTACLE_MARGIN_M


def test_the_scene_cloud_shows_the_obstacle_and_nothing_else():
    env = gym.make("gym_pour/PourFranka-v0", start_lift_m=0.09, scene_cloud=True, n_grains=6).unwrapped
    obs, info = env.reset(seed=0, options={"configuration": "A1->C1"})
    assert int(obs["scene_points_count"][0]) == 0 and "obstacle" not in info  # the arm, bottle and cup are not in it
    obs, info = env.reset(seed=0, options={"configuration": "A1->C1", "obstacle": "box"})
    n = int(obs["scene_points_count"][0])
    assert n > 50 and not obs["scene_points"][n:].any()
    d = obstacles.signed_distance(env._sim.obstacle, obs["scene_points"][:n])
    assert np.abs(d).max() < 0.01  # on the box's surface, within the depth noise
    assert info["obstacle"] == {"kind": "box", "contact_s": 0.0, "touched": False}
    env.close()


def test_a_bottle_pushed_into_the_obstacle_is_counted():
    env = gym.make("gym_pour/PourFranka-v0", start_lift_m=0.09, obstacle="box", n_grains=6, obs_every=0,
                   image_size=(16, 20)).unwrapped
    env.reset(seed=0, options={"configuration": "A1->C1"})
    target = env.bottle_pose().copy()
    box = env._sim.obstacle.centre_m
    info = {}
    for _ in range(11):  # the bottle's base carried through the box
        target[:3] = env.bottle_pose()[:3] + 0.3 * (np.r_[box[:2], 0.05] - env.bottle_pose()[:3])
        _, _, term, trunc, info = env.step(target.astype(np.float32))
        if term or trunc:
            break
    assert info["obstacle"]["touched"] and info["obstacle"]["contact_s"] > 0
    env.close()


def test_an_unknown_obstacle_is_one_clear_error():
    with pytest.raises(PourEnvError, match="obstacle='wall'.*'box', 'bottle', 'shelf'"):
        gym.make("gym_pour/PourHuman-v0", obstacle="wall")


def test_check_env_passes_with_an_obstacle_and_the_scene_cloud():
    from gymnasium.utils.env_checker import check_env

    env = gym.make("gym_pour/PourFranka-v0", start_lift_m=0.09, obstacle="shelf", scene_cloud=True, n_grains=6,
                   image_size=(48, 64))
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    env.close()
