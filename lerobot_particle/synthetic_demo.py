"""``lerobot-particle synthetic-demo``: the geometry pipeline end to end on synthetic pours, in
seconds (no simulator, no model; the main job, ``main-job``, runs the real thing):
noisy tracks -> clean -> Savitzky-Golay -> N x T resampling -> grid order -> cup frame ->
feature statistics (Table 4.1 analogue) -> M candidates -> Mahalanobis selection ->
rotation correction -> rigid poses.
"""

from __future__ import annotations

import math
import time

import numpy as np

from . import geometry as g
from .data.prepare import prepare_track
from .planning import plan_from_candidates


def run_synthetic_demo(seed: int = 0, n_demos: int = 30, n_candidates: int = 20) -> dict:
    """Run the pipeline; returns a JSON-able report."""
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    samples, cups, dropped = [], [], 0
    for _ in range(n_demos):
        track, cup = g.synthetic_pour(rng, T=int(rng.integers(80, 160)), distance_m=float(rng.uniform(0.2, 0.45)))
        raw, valid = g.corrupt_track(track, rng)
        sample, cleaned = prepare_track(raw, valid, cup, rng)
        dropped += cleaned.num_dropped
        samples.append(sample)
        cups.append(cup - cup.mean(axis=0))
    t_prep = time.perf_counter() - t0

    feats = np.stack([g.trajectory_features(s, c) for s, c in zip(samples, cups)])
    stats = g.fit_feature_stats({"pour": feats[:-1]})["pour"]

    # Candidates around the held-out pour, as a generative model would scatter them.
    held_out, cup = samples[-1], cups[-1]
    candidates = []
    for _ in range(n_candidates):
        S = g.similarity_about(np.zeros(3), rng.normal(0, 0.15), rng.uniform(0.8, 1.2))
        tilt = g.axis_angle_matrix([1.0, 0.0, 0.0], rng.normal(0, 0.3) * np.linspace(0, 1, len(held_out)).mean())
        cand = g.apply_similarity(held_out, S) @ tilt.T + rng.normal(0, 0.003, size=held_out.shape)
        candidates.append(cand)
    t1 = time.perf_counter()
    plan = plan_from_candidates(np.stack(candidates), cup, stats)
    t_plan = time.perf_counter() - t1
    metrics = g.trajectory_metrics(plan.track, held_out, cup, stats)
    return {
        "seed": seed,
        "demonstrations": n_demos,
        "dropped_particles": dropped,
        "feature_mean": dict(zip(("d_inter_m", "theta_rot_deg", "theta_rel_deg"),
                                 [stats.mean[0], math.degrees(stats.mean[1]), math.degrees(stats.mean[2])])),
        "feature_std": dict(zip(("d_inter_m", "theta_rot_deg", "theta_rel_deg"),
                                [math.sqrt(stats.cov[0, 0]), math.degrees(math.sqrt(stats.cov[1, 1])),
                                 math.degrees(math.sqrt(stats.cov[2, 2]))])),
        "selected_candidate": plan.index,
        "selected_mahalanobis_sq": float(plan.scores[plan.index]),
        "median_mahalanobis_sq": float(np.median(plan.scores)),
        "final_relative_angle_deg": math.degrees(g.relative_angle(plan.track, cup)),
        "poses": list(plan.poses.shape),
        "metrics_vs_held_out": metrics,
        "prepare_s": t_prep,
        "plan_s": t_plan,
    }
