"""Baseline subcommands of ``lerobot-particle``: record-robot-demos (visual and privileged baselines)."""

from __future__ import annotations

import argparse
import sys

from ..evaluation.protocol import START_LIFT_M


def _record(args) -> int:
    from ..baseline.record import DEFAULT_REPO_IDS, RecordConfig, record_robot_demos
    from ..errors import check_repo_id

    repo_id = args.repo_id or DEFAULT_REPO_IDS[args.observation]
    check_repo_id(repo_id)

    cfg = RecordConfig(num_demos=args.demos, seed=args.seed, configurations=args.configurations,
                       image_size=args.image_size, appearance=args.appearance, start_lift_m=args.start_lift,
                       n_grains=args.grains, vary=not args.no_variation, max_attempts=args.max_attempts,
                       observation=args.observation, protocol=args.protocol)
    log = (lambda msg: print(msg, file=sys.stderr, flush=True)) if args.verbose else None
    ds, stats = record_robot_demos(args.output, cfg, repo_id=repo_id, overwrite=args.overwrite, log=log)
    sec = stats["seconds"]
    print(f"Wrote {ds.meta.total_episodes} robot demonstrations ({ds.meta.total_frames} frames) to {args.output} "
          f"in {sec:.1f} s ({sec / max(stats['attempts'], 1):.1f} s per attempt); "
          f"{stats['kept']} of {stats['attempts']} attempts succeeded, rejected {stats['rejected'] or 'none'}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    from ..baseline.record import BASELINE_CONFIGURATIONS, DEFAULT_REPO_IDS, OBSERVATIONS

    p = sub.add_parser("record-robot-demos",
                       help="record scripted, varied Franka pours (two RGB cameras, or the objects' true poses) as a "
                            "LeRobotDataset for the visual or the privileged baseline")
    p.add_argument("--output", required=True, help="dataset folder to create")
    p.add_argument("--protocol", choices=["lifted", "full"], default="lifted",
                   help="lifted: the bottle starts in the hand, actions are its world poses (the baselines as trained "
                        "so far); full: the arm grasps it from the table, actions are the TCP pose + the gripper")
    p.add_argument("--observation", choices=OBSERVATIONS, default="images",
                   help="what the frames observe besides observation.state: 'images' (observation.images.front/.side, "
                        "the visual baseline) or 'state' (observation.environment_state (14,): the bottle's and the "
                        "cup's true poses, no images; the privileged baseline)")
    p.add_argument("--repo-id", default=None,
                   help=f"default: {DEFAULT_REPO_IDS['images']} (images) or {DEFAULT_REPO_IDS['state']} (state)")
    p.add_argument("--demos", type=int, default=50, help="number of successful demonstrations to keep")
    p.add_argument("--seed", type=int, default=0, help="base seed: attempt k resets with seed + k")
    p.add_argument("--configurations", nargs="*", default=None,
                   help=f"grid configurations, cycled (default: A->B, A->C, B->C: {' '.join(BASELINE_CONFIGURATIONS)})")
    p.add_argument("--image-size", type=int, default=96,
                   help="S: both cameras record S x S RGB (state: the env's front camera, not recorded, renders S x S)")
    p.add_argument("--appearance", default="default", help="gym_pour scene appearance (scene.APPEARANCES)")
    p.add_argument("--start-lift", type=float, default=START_LIFT_M, help="bottle starts grasped this high (m)")
    p.add_argument("--grains", type=int, default=60)
    p.add_argument("--no-variation", action="store_true", help="plain oracle motion (no per-demo variation)")
    p.add_argument("--max-attempts", type=int, default=None, help="give up after this many pours (default 3 x demos + 5)")
    p.add_argument("--overwrite", action="store_true")
    p.add_argument("--verbose", action="store_true", help="log every attempt to stderr")
    p.set_defaults(func=_record)
