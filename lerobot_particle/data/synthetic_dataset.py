"""Small prepared datasets from synthetic pick / pour / place phases (tests, benchmarks).

Each synthetic demonstration is a scene (a cup at the origin, an upright bottle 0.2-0.45 m
away in a random direction) and three rigid phases of the bottle, each run through the same
preparation as real tracks (:func:`lerobot_particle.data.prepare.prepare_track`: tracker noise and
lost particles, cleaning, Savitzky-Golay, N x T resampling, grid order, cup frame):

- ``pick``: the bottle is lifted 8-12 cm and carried a third of the way toward the cup,
  upright (θ_rot ≈ 0);
- ``pour``: :func:`~lerobot_particle.geometry.synthetic_pour`'s motion, tilting 120-145°
  with the opening over the cup;
- ``place``: a pour played backwards from a new resting spot: from tilted over the cup to
  upright on the table.

The cup cloud is resampled to N, grid-ordered (``geometry.prepare_cloud``) and both clouds
are moved into the cup frame (origin at the mean of the N-point cup cloud), as
``data/prepare.py`` prepares real demonstrations.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .. import geometry as g
from .prepare import prepare_track
from .prepared import ACTIONS, PreparedSample, pour_points_of, write_prepared_dataset

BOTTLE_RADIUS_M = 0.035
BOTTLE_HEIGHT_M = 0.20
CUP_RADIUS_M = 0.05
CUP_HEIGHT_M = 0.09


def _bottle_at(rng, distance_m: float, heading_rad: float, n_points: int) -> np.ndarray:
    start = distance_m * np.array([math.cos(heading_rad), math.sin(heading_rad), 0.0])
    return g.cylinder_surface_points(n_points, rng, radius_m=BOTTLE_RADIUS_M, height_m=BOTTLE_HEIGHT_M,
                                     base=start, front_only=True)


def synthetic_phase(action: str, cup_points: np.ndarray, rng, *, T_raw: int = 120, n_bottle: int = 200) -> np.ndarray:
    """A raw (T_raw, n_bottle, 3) world-frame track of the bottle for one action label."""
    cup_centre = cup_points.mean(axis=0)
    heading = rng.uniform(-math.pi, math.pi)
    distance = rng.uniform(0.2, 0.45)
    bottle = _bottle_at(rng, distance, heading, n_bottle)
    if action == "pick":
        return g.pour_track(bottle, cup_centre, T=T_raw, tilt_rad=0.0, lift_m=rng.uniform(0.08, 0.12),
                            approach_m=distance * rng.uniform(0.6, 0.75))
    if action == "pour":
        return g.pour_track(bottle, cup_centre, T=T_raw, tilt_rad=math.radians(rng.uniform(120.0, 145.0)),
                            lift_m=rng.uniform(0.10, 0.14))
    if action == "place":
        forward = g.pour_track(bottle, cup_centre, T=T_raw, tilt_rad=math.radians(rng.uniform(120.0, 145.0)),
                               lift_m=rng.uniform(0.10, 0.14))
        return forward[::-1].copy()
    raise ValueError(f"action: expected one of {ACTIONS}, got {action!r}")


def make_synthetic_samples(n_demos: int, seed: int, actions=ACTIONS, *, N: int = 25, T: int = 100) -> list[PreparedSample]:
    """``n_demos`` scenes x ``actions`` prepared samples (cup frame, grid-ordered), in demo order."""
    rng = np.random.default_rng(seed)
    samples = []
    for demo in range(n_demos):
        cup_raw = g.cylinder_surface_points(150, rng, radius_m=CUP_RADIUS_M, height_m=CUP_HEIGHT_M, front_only=True)
        cup_n = g.prepare_cloud(cup_raw, N, rng)
        cup_local, _ = g.to_cup_frame(cup_n, cup_n)  # origin: the mean of the N-point cup cloud
        for action in actions:
            raw = synthetic_phase(action, cup_raw, rng, T_raw=int(rng.integers(90, 160)))
            noisy, valid = g.corrupt_track(raw, rng, noise_m=0.001)
            track, _ = prepare_track(noisy, valid, cup_n, rng, N=N, T=T)
            samples.append(PreparedSample(track=track, target=cup_local, action=action, source_episode=demo))
    return samples


def make_synthetic_prepared_dataset(root, n_demos: int, seed: int, actions=ACTIONS, *, repo_id: str = "local/synthetic_particle",
                                    validation_fraction: float = 0.2, N: int = 25, T: int = 100, overwrite: bool = False,
                                    requests: list | None = None):
    """Write a prepared particle dataset of synthetic phases at ``root`` (see module doc).

    The last ``validation_fraction`` of the demonstrations (all their phases) form the
    validation split; per-action feature statistics (μ_a, Σ_a of eq. 4.8, and their line on the
    initial distance, thesis 5.6, and where each upright-starting action pours) are fitted on the training split (each action needs at least
    2 training samples). ``requests``: (fill level, share, grains) per demonstration, cycled, carried by
    its samples (``observation.pour_request``) with the statistics' plane on them. Returns the LeRobotDataset.
    """
    samples = make_synthetic_samples(n_demos, seed, actions, N=N, T=T)
    if requests:
        samples = [dataclasses.replace(s, request=np.asarray(requests[s.source_episode % len(requests)], dtype=np.float64))
                   for s in samples]
    n_val_demos = int(round(validation_fraction * n_demos)) if n_demos > 2 else 0
    val_demos = set(range(n_demos - n_val_demos, n_demos))
    splits = {"train": [i for i, s in enumerate(samples) if s.source_episode not in val_demos],
              "validation": [i for i, s in enumerate(samples) if s.source_episode in val_demos]}
    features = {a: np.stack([g.trajectory_features(samples[i].track, samples[i].target)
                             for i in splits["train"] if samples[i].action == a]) for a in actions}
    distances = {a: [g.initial_distance(samples[i].track[0], samples[i].target)
                     for i in splits["train"] if samples[i].action == a] for a in actions}
    asked = {a: np.stack([samples[i].request[:2] for i in splits["train"] if samples[i].action == a]) for a in actions} \
        if requests else None
    stats = g.fit_feature_stats(features, distances, pour_points_of(samples[i] for i in splits["train"]), asked)
    return write_prepared_dataset(samples, root, repo_id, feature_stats=stats, splits=splits,
                                  source={"kind": "synthetic", "seed": int(seed), "n_demos": int(n_demos)},
                                  overwrite=overwrite)
