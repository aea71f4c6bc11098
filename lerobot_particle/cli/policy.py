"""``lerobot-particle validate`` and ``refresh-stats``: a trained particle checkpoint on its data."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import ParticleUsageError


def _validate(args) -> int:
    from ..data import ACTIONS
    from ..data.dataset_files import check_lerobot_dataset_files
    from ..errors import check_output_path
    from ..policy.checkpoint import check_checkpoint
    from ..policy.validation import run_validation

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
    from ..evaluation.trial import apply_policy_overrides, read_policy_config
    from .evaluation import parse_policy_overrides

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
    from ..data.dataset_files import check_lerobot_dataset_files
    from ..errors import check_output_path
    from ..policy.checkpoint import check_checkpoint, refresh_statistics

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


def register(sub: argparse._SubParsersAction) -> None:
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
