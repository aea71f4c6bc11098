"""Cost of planning from M candidates: features + Mahalanobis selection + rotation
correction + rigid poses (target: < 20 ms for M = 20, N = 25, T = 100, so that planning
never costs more than the sampling it follows).

    .venv/bin/python benchmarks/bench_planning.py [--candidates 20] [--repeats 50] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from lerobot_particle import geometry as g
from lerobot_particle.planning import plan_from_candidates
from lerobot_particle.provenance import provenance


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--candidates", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", help="also write the result here")
    args = parser.parse_args()

    rng = np.random.default_rng(args.seed)
    tracks = []
    for _ in range(30):
        track, cup = g.synthetic_pour(rng, T=100, n_bottle=25)
        tracks.append(track)
    stats = g.fit_feature_stats({"pour": np.stack([g.trajectory_features(t, cup) for t in tracks])})["pour"]
    candidates = np.stack([tracks[i % 30] + rng.normal(0, 0.005, size=tracks[0].shape) for i in range(args.candidates)])

    parts = {
        "features": lambda: g.batch_trajectory_features(candidates, cup),
        "selection": lambda: g.mahalanobis_select(feats, stats.mean, stats.cov),
        "correction": lambda: g.correct_rotation(candidates[0], cup, float(stats.mean[2])),
        "poses": lambda: g.poses_from_track(candidates[0]),
        "full plan": lambda: plan_from_candidates(candidates, cup, stats),
    }
    feats = g.batch_trajectory_features(candidates, cup)
    result = {}
    for name, fn in parts.items():
        fn()  # warm-up
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        result[name] = {"median_ms": 1e3 * statistics.median(times), "p90_ms": 1e3 * sorted(times)[int(0.9 * len(times))]}
    meta = {"M": args.candidates, "N": 25, "T": 100, "repeats": args.repeats, "numpy": np.__version__,
            **provenance(args.seed)}
    print(f"Planning cost, M={args.candidates} N=25 T=100 ({meta['machine']}, commit {meta['commit']})")
    for name, r in result.items():
        print(f"  {name:12s} median {r['median_ms']:7.2f} ms   p90 {r['p90_ms']:7.2f} ms")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"meta": meta, "result": result}, f, indent=2)


if __name__ == "__main__":
    main()
