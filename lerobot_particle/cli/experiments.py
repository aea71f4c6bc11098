"""``lerobot-particle main-job``, ``experiments``, ``closed-loop-eval``, ``amount-eval`` and ``baseline-eval``: the
runs that make the results page (their splits: ``evaluation/registry.py``)."""

from __future__ import annotations

import argparse

from ..evaluation.protocol import LOOP_REPLAN_HZ
from .evaluation import add_run_options, parse_policy_overrides, run_options


def _main_job(args) -> int:
    from ..evaluation.main_job import MainJobConfig, run_main_job

    run_main_job(MainJobConfig(output=args.output, seed=args.seed, demos=args.demos, val_demos=args.val_demos,
                               train_steps=args.train_steps, trials=args.trials, grains=args.grains,
                               franka_configurations=args.franka_configurations,
                               kinova_configurations=args.kinova_configurations,
                               ur5e_configurations=args.ur5e_configurations, resume=args.resume,
                               position_jitter_m=args.position_jitter, placement=args.placement, obstacles=tuple(args.obstacles),
                               fills=tuple(args.fills), pour_amounts=tuple(args.pour_amounts),
                               rigid_translation_scale_m=(None if args.rigid_translation_scale is None
                                                          else tuple(args.rigid_translation_scale)),
                               cup_centre=args.cup_centre,
                               rigid_reference=args.rigid_reference, workers=args.workers,
                               train_loader_workers=args.train_loader_workers, tracker=args.tracker,
                               protocols=tuple(args.protocols)))
    return 0


def _experiments(args) -> int:
    from ..evaluation.experiments import run_experiments

    times = run_experiments(args.runs, seed=args.seed, trials=args.trials, only=args.only, **run_options(args))
    print("wall times: " + ", ".join(f"{k} {v / 60:.1f} min" for k, v in times.items()))
    return 0


def _closed_loop_eval(args) -> int:
    from ..evaluation.experiments import run_closed_loop_comparison

    times = run_closed_loop_comparison(args.runs, seed=args.seed, trials=args.trials, only=args.only,
                                       modes=tuple(args.modes), replan_hz=args.replan_hz, **run_options(args))
    print("wall times: " + ", ".join(f"{k} {v / 60:.1f} min" for k, v in times.items()))
    return 0


def _amount_eval(args) -> int:
    from ..evaluation.experiments import run_amount_comparison

    parse_policy_overrides(args.policy_override)  # a malformed KEY=VALUE fails before anything runs
    times = run_amount_comparison(args.runs, seed=args.seed, only=args.only, modes=tuple(args.modes),
                                  configurations=args.configurations, replan_hz=args.replan_hz, conditioned=args.conditioned,
                                  variant=args.variant, policy_overrides=args.policy_override, **run_options(args))
    print("wall times: " + ", ".join(f"{k} {v / 60:.1f} min" for k, v in times.items()))
    return 0


def _baseline_eval(args) -> int:
    from ..evaluation.experiments import run_baseline_comparison

    times = run_baseline_comparison(args.runs, args.baseline, seed=args.seed, only=args.only,
                                    trial_scale=args.trial_scale, policies=tuple(args.policies),
                                    baseline_overrides=args.baseline_override, **run_options(args))
    print("wall times: " + ", ".join(f"{k} {v / 60:.1f} min" for k, v in times.items()))
    return 0


#: amount-eval --variant's names (evaluation.registry.AMOUNT_VARIANTS; not imported here, so that the CLI starts quickly)
AMOUNT_VARIANT_NAMES = ("no_pour_point", "no_rotation", "random_order", "reference", "single")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("baseline-eval", help="visual baseline vs. the particle policy on the same splits and seeds "
                                             "(thesis Tables 5.5, 5.6, appearance shift)")
    p.add_argument("--runs", default="runs/main", help="the main job's output folder (its particle checkpoint)")
    p.add_argument("--baseline", required=True, help="the visual policy's checkpoint (.../pretrained_model)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--only", nargs="*", default=None, help="a subset of the splits (subset, cup_white, ...)")
    p.add_argument("--trial-scale", type=float, default=1.0, help="scale the trials per configuration")
    p.add_argument("--policies", nargs="+", default=["particle", "baseline"], choices=["particle", "baseline"])
    p.add_argument("--baseline-override", action="append", metavar="KEY=VALUE",
                   help="config override for the baseline (VALUE in JSON or a bare string), e.g. noise_scheduler_type=DDPM")
    add_run_options(p)
    p.set_defaults(func=_baseline_eval)

    p = sub.add_parser("experiments", help="ablations, unseen objects and random order with the main job's checkpoint")
    p.add_argument("--runs", default="runs/main", help="the main job's output folder")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--trials", type=int, default=4)
    p.add_argument("--only", nargs="*", default=None, help="a subset of the experiment names")
    add_run_options(p)
    p.set_defaults(func=_experiments)

    p = sub.add_parser("closed-loop-eval", help="open vs. closed loop on the main grid, the perturbations (cup shift, "
                                                "grasp slip, first-frame noise) and the unseen cup and bottle")
    p.add_argument("--runs", default="runs/main", help="the main job's output folder (its particle checkpoint)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--trials", type=int, default=4)
    p.add_argument("--only", nargs="*", default=None, help="a subset of the splits (main, cup_shift, grasp_slip, ...)")
    p.add_argument("--modes", nargs="+", default=["open", "closed"], choices=["open", "closed", "closed_segmentation"],
                   help="open: the thesis; closed: the clouds re-read through the pixel tracker; closed_segmentation: "
                        "through each frame's segmentation buffer")
    p.add_argument("--replan-hz", type=float, default=LOOP_REPLAN_HZ, help="the closed loop's rate (Hz; the env acts at 10 Hz)")
    add_run_options(p)
    p.set_defaults(func=_closed_loop_eval)

    p = sub.add_parser("amount-eval", help="the fill level x the amount asked (25-100 %% each), open vs. closed loop "
                                           "(the closed loop watches the cup fill and ends the pour at the amount)")
    p.add_argument("--runs", default="runs/main", help="the main job's output folder (its particle checkpoint)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--only", nargs="*", default=None, help="a subset of the cells (f25_a25 ... f100_a100)")
    p.add_argument("--modes", nargs="+", default=["open", "closed"], choices=["open", "closed"])
    p.add_argument("--configurations", nargs="*", default=None, help="fewer configurations than the 12 of the subset")
    p.add_argument("--replan-hz", type=float, default=10.0, help="the closed loop's rate (Hz; it watches every frame)")
    p.add_argument("--conditioned", action="store_true",
                   help="the amount job's checkpoint (<runs>/amount_job: main-job --fills ... --pour-amounts ...), conditioned "
                        "on the request, into <runs>/amount_conditioned_<cell>/<mode>")
    p.add_argument("--variant", default=None, choices=AMOUNT_VARIANT_NAMES,
                   help="one part changed, on the same seeds, into <runs>/amount_<variant>_<cell>/<mode>: the reference "
                        "(the nearest demonstrations replayed, no model) or a Table 5.4 variant")
    p.add_argument("--policy-override", action="append", metavar="KEY=VALUE",
                   help="a policy config setting for every trial (VALUE in JSON or a bare string), passed to grid-eval, e.g. "
                        "amount_anticipation_s=0 for a checkpoint saved with an older closed loop's settings")
    add_run_options(p)
    p.set_defaults(func=_amount_eval)

    p = sub.add_parser("main-job", aliases=["pipeline"],
                       help="the main job (make demo): collect -> prepare -> lerobot-train -> validate -> grid-eval on the "
                            "Franka grid, the Kinova's row 2 and the UR5e grid")
    p.add_argument("--output", default="runs/main")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--demos", type=int, default=50)
    p.add_argument("--val-demos", type=int, default=9)
    p.add_argument("--train-steps", type=int, default=6000)
    p.add_argument("--trials", type=int, default=2, help="trials per configuration of every grid (default 2)")
    p.add_argument("--protocols", nargs="+", choices=["full", "lifted"], default=["full", "lifted"],
                   help="the grids' protocols: the full task (grasp, pour, put back) and/or the lifted one")
    p.add_argument("--grains", type=int, default=60)
    p.add_argument("--franka-configurations", nargs="*", default=None, help="default: all 24")
    p.add_argument("--kinova-configurations", nargs="*", default=None,
                   help="default: row 2 (thesis 5.6); given with no configuration: skip the Kinova")
    p.add_argument("--ur5e-configurations", nargs="*", default=None,
                   help="default: all 24; given with no configuration: skip the UR5e")
    p.add_argument("--resume", action="store_true", help="skip steps whose outputs exist")
    p.add_argument("--cup-centre", default="axis", metavar="mean|axis",
                   help="the cup frame's origin for prepare and training (prepare --cup-centre, --policy.cup_centre): "
                        "the cup's symmetry axis (default) or the cup cloud's mean (the thesis)")
    p.add_argument("--rigid-reference", default="axis", metavar="centroid|axis|axis_middle",
                   help="what the generated rigid motion turns about (--policy.rigid_reference): a point on the "
                        "bottle's symmetry axis level with its centroid (default), the point on that axis halfway "
                        "between the cloud's ends, or the observed cloud's centroid")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes of collect and of each grid evaluation (collect / grid-eval --workers; "
                        "default: one per CPU); the dataset and the reports are the same for any number")
    p.add_argument("--position-jitter", type=float, default=None, metavar="METRES",
                   help="collect the demonstrations at continuous placements: each object within this many metres "
                        "(per axis) of its grid point (default: collect's 0.003; up to 0.10)")
    p.add_argument("--placement", choices=["grid", "table"], default="grid",
                   help="collect --placement: the grid points (default) or anywhere on the table but its held-out corner")
    p.add_argument("--obstacles", nargs="*", default=[], choices=["none", "box", "bottle", "shelf"],
                   help="collect --obstacles: one drawn per demonstration, so that the human's detours are in the data")
    p.add_argument("--fills", nargs="*", type=float, default=[], metavar="SHARE",
                   help="collect --fills: one fill level drawn per demonstration; the model is conditioned on the request")
    p.add_argument("--pour-amounts", nargs="*", type=float, default=[], metavar="SHARE",
                   help="collect --pour-amounts: one share of the content to pour drawn per demonstration")
    p.add_argument("--rigid-translation-scale", type=float, nargs=3, default=None, metavar=("X", "Y", "Z"),
                   help="lerobot-train --policy.rigid_translation_scale_m (metres; default: the policy's 0.5 0.5 0.2); "
                        "demonstrations that lift the bottle over an obstacle need a higher Z, e.g. 0.5 0.5 0.3")
    p.add_argument("--tracker", choices=["pixel", "simulated"], default="pixel",
                   help="collect --tracker: the pixel tracker on the rendered RGB-D video (default) or the simulated "
                        "tracker (true poses plus a noise model)")
    p.add_argument("--train-loader-workers", type=int, default=0,
                   help="lerobot-train --num_workers (default 0: in the training process; 1: the next batch loads on "
                        "another core, which trains another, equally seeded, checkpoint)")
    p.set_defaults(func=_main_job)
