"""``lerobot-particle synthetic-demo``: the geometry pipeline alone on synthetic pours."""

from __future__ import annotations

import argparse
import json

from ..errors import ParticleUsageError


def _demo(args) -> int:
    from ..synthetic_demo import run_synthetic_demo

    if args.demos < 3:  # >= 2 demonstrations fit the feature statistics, one more is held out
        raise ParticleUsageError(f"--demos {args.demos}: the synthetic demo needs at least 3 demonstrations")
    if args.candidates < 1:
        raise ParticleUsageError(f"--candidates {args.candidates}: M must be at least 1")
    if args.seed < 0:
        raise ParticleUsageError(f"--seed {args.seed}: expected a seed >= 0")
    report = run_synthetic_demo(seed=args.seed, n_demos=args.demos, n_candidates=args.candidates)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    fm, fs = report["feature_mean"], report["feature_std"]
    print(f"Synthetic pours: {report['demonstrations']} demonstrations, seed {report['seed']}, "
          f"{report['dropped_particles']} particle tracks dropped by cleaning")
    print("Feature statistics (Table 4.1 analogue, action 'pour'):")
    print(f"  distance between objects   {fm['d_inter_m']:.3f} m   ± {fs['d_inter_m']:.3f}")
    print(f"  object rotation            {fm['theta_rot_deg']:.2f} deg ± {fs['theta_rot_deg']:.2f}")
    print(f"  relative orientation       {fm['theta_rel_deg']:.2f} deg ± {fs['theta_rel_deg']:.2f}")
    print(f"Plan: candidate {report['selected_candidate']} of {args.candidates}, D_M^2 "
          f"{report['selected_mahalanobis_sq']:.2f} (median {report['median_mahalanobis_sq']:.2f}); "
          f"corrected relative angle {report['final_relative_angle_deg']:.1f} deg; poses {report['poses']}")
    print("Metrics against the held-out pour (Table 5.1 rows):")
    for key, value in report["metrics_vs_held_out"].items():
        print(f"  {key:32s} {value:.4f}")
    print(f"Time: prepare {report['prepare_s']:.2f} s, plan {1000 * report['plan_s']:.1f} ms")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    demo = sub.add_parser("synthetic-demo", aliases=["demo"],
                          help="the geometry pipeline alone on synthetic pours (no simulator, no model), in seconds")
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--demos", type=int, default=30, help="number of synthetic demonstrations")
    demo.add_argument("--candidates", type=int, default=20, help="M, candidates per plan")
    demo.add_argument("--json", action="store_true", help="print the report as JSON")
    demo.set_defaults(func=_demo)
