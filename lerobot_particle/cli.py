"""``lerobot-particle``: the project's command line."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from .errors import TRACEBACK_ENV, ParticleUsageError, is_user_error, one_line


def _demo(args) -> int:
    from .demo import run_synthetic_demo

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


def _validate(args) -> int:
    from .data import ACTIONS
    from .data.dataset_files import check_lerobot_dataset_files
    from .errors import check_checkpoint, check_output_path
    from .policy.validation import run_validation

    if args.candidates < 1:
        raise ParticleUsageError(f"--candidates {args.candidates}: M must be at least 1 (1 = a single sample, no selection)")
    if args.plots < 0:
        raise ParticleUsageError(f"--plots {args.plots}: expected 0 or more plots")
    if args.seed < 0:
        raise ParticleUsageError(f"--seed {args.seed}: expected a seed >= 0")
    actions = [a.strip() for a in args.actions.split(",")]
    if args.actions != "all" and (not all(actions) or set(actions) - set(ACTIONS)):
        raise ParticleUsageError(f"--actions {args.actions!r}: expected 'all' or a comma-separated subset of {list(ACTIONS)}")
    check_checkpoint(args.policy_path, policy_type="particle")
    check_lerobot_dataset_files(args.dataset_root, kind="prepared")
    output = Path(args.output) if args.output is not None else Path(args.policy_path) / "validation"
    if output.exists() and not output.is_dir():
        raise ParticleUsageError(f"--output {output}: a file, not a folder; choose another output folder")
    check_output_path(output, inputs={"prepared dataset": args.dataset_root})
    from .cli_eval import parse_policy_overrides
    from .evaluation.grid import apply_policy_overrides, read_policy_config

    overrides = parse_policy_overrides(args.policy_override)
    config = apply_policy_overrides(read_policy_config(args.policy_path), overrides) if overrides else None
    report = run_validation(args.policy_path, args.dataset_root, output=args.output, num_candidates=args.candidates,
                            split=args.split, seed=args.seed, n_plots=args.plots,
                            actions=args.actions if args.actions == "all" else ",".join(actions), config=config,
                            policy_overrides=overrides)
    print(report["table"])
    print(f"Wrote {report['output']}/validation.json, validation.md and {len(report['plots'])} plot(s)")
    return 0


def _refresh_stats(args) -> int:
    from .data.dataset_files import check_lerobot_dataset_files
    from .errors import check_checkpoint, check_output_path
    from .policy.statistics import refresh_statistics

    check_checkpoint(args.policy_path, policy_type="particle")
    check_lerobot_dataset_files(args.dataset_root, kind="prepared")
    check_output_path(args.output, inputs={"checkpoint": args.policy_path, "prepared dataset": args.dataset_root})
    report = refresh_statistics(args.policy_path, args.dataset_root, args.output)
    for label, row in report["actions"].items():
        print(f"  {label}: features {'unchanged' if row['features_unchanged'] else 'CHANGED'}; "
              + (f"pour point (along, lateral, above rim) {row['pour_point_mean_cm']} cm" if row["pour_point_mean_cm"]
                 else "no pour point"))
    print(f"Wrote {report['output']} (the weights of {args.policy_path}, the statistics of {args.dataset_root})")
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
    val.add_argument("--policy-override", action="append", metavar="KEY=VALUE",
                     help="set a field of the checkpoint's config (VALUE in JSON), e.g. selection_distance_conditioned=true")
    val.set_defaults(func=_validate)
    ref = sub.add_parser("refresh-stats", help="a checkpoint with its feature statistics re-read from its prepared "
                         "dataset (e.g. the pour point, kept since), weights unchanged")
    ref.add_argument("--policy.path", dest="policy_path", required=True, help="checkpoint folder (.../pretrained_model)")
    ref.add_argument("--dataset.root", dest="dataset_root", required=True,
                     help="the prepared particle dataset it was trained on (re-run `lerobot-particle prepare` first)")
    ref.add_argument("--output", required=True, help="the new checkpoint folder")
    ref.set_defaults(func=_refresh_stats)
    from .cli_data import register as register_data_commands

    register_data_commands(sub)
    from .cli_eval import register as register_eval_commands

    register_eval_commands(sub)
    from .cli_baseline import register as register_baseline_commands

    register_baseline_commands(sub)
    from .cli_view import register as register_view_command

    register_view_command(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand. The error contract (docs/errors.md): argparse's own usage errors and
    ``--help`` behave as argparse does (exit 2 / 0); a :class:`~lerobot_particle.errors.ParticleError`
    or gym_pour's ``PourEnvError`` becomes one line on stderr and exit status 2; any other
    exception is a bug and keeps its traceback."""
    from .quiet import quiet_torchcodec_fallback

    args = build_parser().parse_args(argv)
    quiet_torchcodec_fallback()  # LeRobot's ~200-line notice that FFmpeg is missing is not our output
    try:
        return args.func(args)
    except Exception as exc:
        if not is_user_error(exc) or os.environ.get(TRACEBACK_ENV, "") not in ("", "0"):
            raise
        print(f"lerobot-particle {args.command}: error: {one_line(exc, 2000)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
