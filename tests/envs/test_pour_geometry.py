"""gym_pour.pour_geometry: the opening's offset from the cup at the deepest tilt, on known poses
and on the scripted human's own pour (a real MuJoCo episode)."""

import math

import gymnasium as gym
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gym_pour import pour_geometry as pg
from gym_pour.scene import bottle_spec, cup_spec

BOTTLE, CUP = bottle_spec("original"), cup_spec("original")


def bottle_pose_with_opening_at(opening, tilt_deg: float, axis) -> np.ndarray:
    """A bottle pose tilted by ``tilt_deg`` about ``axis`` whose opening centre is at ``opening``."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(math.radians(tilt_deg) * np.asarray(axis, float)).as_matrix()
    T[:3, 3] = np.asarray(opening, float) - T[:3, :3] @ [0, 0, BOTTLE.height_m]
    return T


def test_known_offset_split_along_the_pour_direction():
    cup = np.eye(4)
    cup[:3, 3] = [0.5, 0.2, 0.0]
    d = pg.pour_direction([0.5, 0.0], [0.5, 0.2])  # the bottle starts at -y of the cup: pours toward +y
    np.testing.assert_allclose(d, [0, 1])
    rim = np.array([0.5, 0.2, CUP.height_m])
    # 1 cm short of the axis (on the bottle's side), 2 cm to the left of the pour direction (-x), 3 cm up
    Tb = bottle_pose_with_opening_at(rim + [-0.02, -0.01, 0.03], 130.0, [1, 0, 0])
    off = pg.opening_offset(Tb, cup, BOTTLE, CUP, d)
    assert off["tilt_deg"] == pytest.approx(130.0)
    assert off["above_rim_m"] == pytest.approx(0.03)
    assert off["along_pour_m"] == pytest.approx(-0.01)
    assert off["lateral_m"] == pytest.approx(0.02)
    assert off["radial_m"] == pytest.approx(math.hypot(0.01, 0.02))
    # toward the robot (the origin): the unit vector from the rim centre to the origin, horizontally
    u = -rim[:2] / np.linalg.norm(rim[:2])
    assert off["toward_robot_m"] == pytest.approx(np.array([-0.02, -0.01]) @ u)


def test_deepest_tilt_picks_the_deepest_pose_and_the_tracker_agrees():
    cup = np.eye(4)
    cup[:3, 3] = [0.4, 0.0, 0.0]
    d = pg.pour_direction([0.4, -0.2], [0.4, 0.0])
    rim = np.array([0.4, 0.0, CUP.height_m])
    tilts = [0.0, 60.0, 125.0, 140.0, 120.0]
    poses = np.stack([bottle_pose_with_opening_at(rim + [0, -0.01 * k, 0.04], t, [1, 0, 0])
                      for k, t in enumerate(tilts)])
    out = pg.deepest_tilt_offset(poses, cup, BOTTLE, CUP, d)
    assert out["step"] == 3 and out["tilt_deg"] == pytest.approx(140.0)
    assert out["along_pour_m"] == pytest.approx(-0.03)
    tracker = pg.DeepestTilt(BOTTLE, CUP, d)
    for k, T in enumerate(poses):
        tracker.update(T, cup, k)
    assert tracker.offset == pytest.approx(out)
    # rigid invariance: moving the whole scene moves nothing relative to the cup
    shift = np.eye(4)
    shift[:3, 3] = [0.1, -0.05, 0.0]
    moved = pg.deepest_tilt_offset(shift @ poses, shift @ cup, BOTTLE, CUP, d)
    for k in ("above_rim_m", "along_pour_m", "lateral_m", "radial_m", "tilt_deg"):
        assert moved[k] == pytest.approx(out[k], abs=1e-12)


def test_bad_input_raises():
    with pytest.raises(ValueError, match="on the cup's axis"):
        pg.pour_direction([0.3, 0.1], [0.3, 0.1])
    with pytest.raises(ValueError, match=r"\(K, 4, 4\)"):
        pg.deepest_tilt_offset(np.eye(4), np.eye(4), BOTTLE, CUP, [1, 0])


def test_human_pour_lands_where_the_demonstration_put_the_opening():
    """PourHuman-v0 places the opening ``pour_height_m`` above the rim and ``pour_offset_frac``
    of the rim radius short of the cup's axis at full tilt (gym_pour.human): info says so."""
    env = gym.make("gym_pour/PourHuman-v0", n_grains=10, obs_every=0, image_size=(32, 40))
    _, info = env.reset(seed=3, options={"configuration": "A2->C2"})
    assert info["pour_geometry"]["step"] == 0 and info["pour_geometry"]["tilt_deg"] < 1.0
    params = info["demo_params"]
    terminated = truncated = False
    while not (terminated or truncated):
        _, _, terminated, truncated, info = env.step(env.unwrapped.bottle_pose())
    geo = info["pour_geometry"]
    env.close()
    # the deepest tilt: the pour angle plus at most the wobble
    assert math.degrees(params["pour_rad"]) - 1 < geo["tilt_deg"] < math.degrees(params["pour_rad"] + params["wobble_rad"]) + 1
    assert geo["above_rim_m"] == pytest.approx(params["pour_height_m"], abs=0.006)
    assert geo["along_pour_m"] == pytest.approx(-params["pour_offset_frac"] * CUP.inner_radius_rim_m, abs=0.006)
    assert abs(geo["lateral_m"]) < 0.01  # the yaw drift turns the bottle about its axis, not the opening aside


def test_pour_offset_of_a_plan_uses_the_scene_at_reset():
    env = gym.make("gym_pour/PourFranka-v0", n_grains=4, obs_every=0).unwrapped
    _, info = env.reset(seed=0, options={"configuration": "B2->C2"})
    T0 = info["T_world_bottle"]
    still = env.pour_offset_of(np.stack([T0, T0]))
    assert still["tilt_deg"] < 1.0 and still["step"] == 0
    # the same numbers as the running episode's own record at reset
    for k in pg.FIELDS:
        assert still[k] == pytest.approx(info["pour_geometry"][k], abs=1e-9)
    assert set(pg.FIELDS) <= set(info["pour_geometry"])
    env.close()


def test_off_grid_placements_stay_apart_and_on_grid_ones_are_never_redrawn():
    from gym_pour import tasks

    # up to 3 cm per axis the closest grid points (20 cm) stay farther apart than the minimum:
    # on-grid episodes draw exactly once, as they always did
    assert 0.20 - 2 * math.sqrt(2) * 0.03 > tasks.MIN_OBJECT_SEPARATION_M
    env = gym.make("gym_pour/PourHuman-v0", n_grains=4, obs_every=0, image_size=(16, 20)).unwrapped
    seen = []
    for seed in range(12):
        _, info = env.reset(seed=seed, options={"configuration": "A1->B1", "position_jitter_m": 0.10})
        b, c = np.array(info["placement"]["bottle_xy_m"]), np.array(info["placement"]["cup_xy_m"])
        assert np.linalg.norm(b - c) >= tasks.MIN_OBJECT_SEPARATION_M
        assert np.all(np.abs(b - env.configuration.bottle_xy_m) <= 0.10)
        assert np.all(np.abs(c - env.configuration.cup_xy_m) <= 0.10)
        np.testing.assert_allclose(info["T_world_bottle"][:2, 3], b, atol=2e-3)  # the bottle stands there
        seen.append(np.abs(b - env.configuration.bottle_xy_m).max())
    assert max(seen) > 0.05  # really off the grid, not a 3 mm jitter
    _, again = env.reset(seed=3, options={"configuration": "A1->B1", "position_jitter_m": 0.10})
    _, first = env.reset(seed=3, options={"configuration": "A1->B1", "position_jitter_m": 0.10})
    assert again["placement"] == first["placement"]  # seeded
    env.close()
