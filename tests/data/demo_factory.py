"""Synthetic demonstrations and cameras for the data tests (a module of its own: two
folders' conftest.py files cannot both be imported as ``conftest``)."""

import math

import numpy as np

from lerobot_particle import geometry as g
from lerobot_particle.data.raw import RawEpisode


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """T_world_cam of an OpenCV camera (x right, y down, z forward) at ``eye`` facing ``target``."""
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], axis=1)
    T[:3, 3] = eye
    return T


def synthetic_demo(rng, *, n_bottle=60, n_cup=40, noise=True) -> tuple[RawEpisode, tuple[int, int]]:
    """Pick (lift 10 cm) -> pour (over the cup, tilt ~130 deg, hold) -> place (back and down)."""
    cup = g.cylinder_surface_points(n_cup, rng, radius_m=0.05, height_m=0.09, front_only=True)
    heading = rng.uniform(-math.pi, math.pi)
    start = 0.3 * np.array([math.cos(heading), math.sin(heading), 0.0])
    bottle = g.cylinder_surface_points(n_bottle, rng, radius_m=0.035, height_m=0.2, base=start, front_only=True)
    n_pick, n_pour, n_hold, n_place = 30, 50, 10, 50
    lift = np.linspace(0, 0.1, n_pick)[:, None, None] * np.array([0, 0, 1.0])
    pick = bottle[None] + lift
    pour = g.pour_track(pick[-1], cup.mean(0), T=n_pour, tilt_rad=math.radians(130), lift_m=0.05)
    hold = np.repeat(pour[-1:], n_hold, axis=0)
    place = np.concatenate([pour[::-1], pick[::-1]])[:: max(1, (n_pour + n_pick) // n_place)][:n_place]
    track = np.concatenate([pick, pour, hold, place])
    T = len(track)
    cup_track = np.repeat(cup[None], T, axis=0)
    phases = ["pick"] * n_pick + ["pour"] * (n_pour + n_hold) + ["place"] * (T - n_pick - n_pour - n_hold)
    valid_b = np.ones(track.shape[:2], bool)
    valid_c = np.ones(cup_track.shape[:2], bool)
    if noise:
        track, valid_b = g.corrupt_track(track, rng, noise_m=0.0015, dropout_prob=0.0005, n_outliers=2)
        cup_track, valid_c = g.corrupt_track(cup_track, rng, noise_m=0.0015, dropout_prob=0.0005, n_outliers=1)
    ep = RawEpisode(tracks={"bottle": track, "cup": cup_track}, valid={"bottle": valid_b, "cup": valid_c}, phases=phases)
    return ep, (n_pick, n_pick + n_pour + n_hold)
