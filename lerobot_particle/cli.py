"""``lerobot-particle``: the project's command line."""

from __future__ import annotations

import argparse
import json
import sys


def _demo(args) -> int:
    from .demo import run_synthetic_demo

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


def _validate(args) -> int:
    from .data import ParticleDataError
    from .policy.errors import ParticlePolicyError
    from .policy.validation import run_validation

    try:
        report = run_validation(args.policy_path, args.dataset_root, output=args.output, num_candidates=args.candidates,
                                split=args.split, seed=args.seed, n_plots=args.plots, actions=args.actions)
    except (ParticlePolicyError, ParticleDataError) as exc:
        print(f"lerobot-particle validate: error: {exc}", file=sys.stderr)
        return 2
    print(report["table"])
    print(f"Wrote {report['output']}/validation.json, validation.md and {len(report['plots'])} plot(s)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="lerobot-particle", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="run the geometry pipeline on synthetic pours and print its features")
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--demos", type=int, default=30, help="number of synthetic demonstrations")
    demo.add_argument("--candidates", type=int, default=20, help="M, candidates per plan")
    demo.add_argument("--json", action="store_true", help="print the report as JSON")
    demo.set_defaults(func=_demo)
    val = sub.add_parser("validate", help="Table 5.1 / 5.2 metrics of a trained policy on a prepared dataset's validation split")
    val.add_argument("--policy.path", dest="policy_path", required=True, help="checkpoint folder (.../pretrained_model)")
    val.add_argument("--dataset.root", dest="dataset_root", required=True, help="prepared particle dataset")
    val.add_argument("--candidates", type=int, default=20, help="M, candidates per sample (1 = single sample only)")
    val.add_argument("--output", default=None, help="output folder (default: <policy.path>/validation)")
    val.add_argument("--split", default="validation")
    val.add_argument("--actions", default="all", help="comma-separated action labels to evaluate, or 'all'")
    val.add_argument("--plots", type=int, default=3, help="number of generated-vs-truth PNGs")
    val.add_argument("--seed", type=int, default=0)
    val.set_defaults(func=_validate)
    from .cli_data import register as register_data_commands

    register_data_commands(sub)
    from .cli_eval import register as register_eval_commands

    register_eval_commands(sub)
    from .cli_baseline import register as register_baseline_commands

    register_baseline_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from .data.errors import ParticleDataError
    from .geometry import GeometryError

    try:
        return args.func(args)
    except (ParticleDataError, GeometryError) as exc:
        print(f"lerobot-particle {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
