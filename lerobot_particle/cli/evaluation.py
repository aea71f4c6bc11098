"""``lerobot-particle grid-eval`` (thesis 5.2-5.6 in gym_pour), ``results`` (the results page and the
README's table) and ``human-eval`` (where the scripted demonstrator pours)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..evaluation.protocol import ARMS, EPISODE_STEPS, FULL_EPISODE_STEPS, PROTOCOLS, START_LIFT_M


def parse_policy_overrides(items) -> dict:
    """``--policy-override KEY=VALUE`` items (VALUE in JSON, else a bare string) as a dict."""
    from ..evaluation.errors import EvaluationError

    overrides = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep:
            raise EvaluationError(f"--policy-override {item!r}: expected KEY=VALUE (VALUE in JSON, e.g. "
                                  f"start_anchor_fraction=0.5)")
        try:
            overrides[key] = json.loads(value)
        except json.JSONDecodeError:
            overrides[key] = value  # a bare string
    return overrides


def run_options(args) -> dict:
    return {"workers": args.workers, "ray_address": args.ray_address}


def _grid_eval(args) -> int:
    from ..evaluation.grid import GridEvalConfig, grid_eval

    overrides = {}
    if args.no_rotation_correction:
        overrides["use_rotation_correction"] = False
    if args.single_inference:
        overrides.update(use_selection=False, num_candidates=1)
    if args.candidates is not None:
        overrides["num_candidates"] = args.candidates
    if args.random_point_order:
        overrides["random_point_order"] = True
    if args.nearest_demonstration:  # the non-learned reference: the same planner, the demonstrations as candidates
        overrides.update(generator="nearest_demonstration", reference_dataset=str(Path(args.nearest_demonstration).resolve()))
    overrides.update(parse_policy_overrides(args.policy_override))
    from ..lerobot_env import perturbation_kwargs

    perturbations = perturbation_kwargs(args.cup_shift, args.grasp_slip, args.first_frame_noise)
    cfg = GridEvalConfig(policy_path=args.policy_path, robot=args.robot, protocol=args.protocol,
                         configurations=args.configurations,
                         trials=args.trials, seed=args.seed, cup=args.cup, bottle=args.bottle, n_grains=args.grains,
                         fill=args.fill, pour_amount=args.pour_amount, episode_length=args.episode_length, start_lift_m=args.start_lift,
                         feasibility_filter=not args.no_feasibility_filter, appearance=args.appearance,
                         policy_overrides=overrides, torch_threads=args.torch_threads, perturbations=perturbations,
                         position_jitter_m=args.position_jitter, placement=args.placement, obstacle=args.obstacle,
                         stop_when_settled=not args.full_episodes,
                         perception=args.perception,
                         **run_options(args))
    report = grid_eval(cfg, args.output)
    print(report["table"])
    print(f"report: {args.output}/report.json, heat map: {args.output}/heatmap.png")
    return 0


def _results(args) -> int:
    from ..evaluation.publish import archive_reports, write_results_page

    runs = args.runs
    if args.archive:  # the page is made from the copies, so that it regenerates from the repository alone
        runs = archive_reports(args.runs, args.archive)
        print(f"copied the reports of {args.runs} to {args.archive}")
    path = write_results_page(runs, args.output, validation=args.validation, title=args.title, readme=args.readme,
                              compare=args.compare)
    print(f"wrote {path}" + (f" and the headline table of {args.readme}" if args.readme else ""))
    return 0


def add_run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes, each loading the policy once and running whole trials (default 1: "
                        "this process); with --ray-address the Ray actors (default: one per CPU of the cluster). The "
                        "report is the same, trial for trial, for any number")
    p.add_argument("--ray-address", default=None,
                   help="run the trials on a Ray cluster (pip install -e '.[ray]'): 'local' starts a local instance, "
                        "'auto' or host:port joins one (its nodes need this package and the checkpoint path)")


def _human_eval(args) -> int:
    from ..evaluation.pour_offsets import human_eval

    report = human_eval(args.output, configurations=args.configurations, trials=args.trials, seed=args.seed,
                        n_grains=args.grains)
    print(report["table"])
    print(f"report: {args.output}/report.json")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("human-eval", help="the scripted human demonstrator (the training data's) on the grid: its "
                                          "grading and where its opening pours (the results page compares the arms)")
    p.add_argument("--configurations", nargs="*", default=None, help="e.g. A1->C1 A2->C2 (default: all 24)")
    p.add_argument("--trials", type=int, default=2, help="seeded demonstrations per configuration")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--grains", type=int, default=60)
    p.add_argument("--output", required=True, help="folder for report.json and heatmap.png (e.g. runs/main/human_pours)")
    p.set_defaults(func=_human_eval)

    p = sub.add_parser("results", help="write the results page from grid-eval reports (<runs>/<experiment>/report.json)")
    p.add_argument("--runs", required=True, help="folder holding one sub-folder per experiment")
    p.add_argument("--output", default="docs/results.md")
    p.add_argument("--archive", default=None, help="first replace this folder by copies of the reports, the validation "
                   "and pipeline.json (e.g. docs/results/current), and make the page from them")
    p.add_argument("--title", default="Results in simulation (gym_pour)", help="the page's heading")
    p.add_argument("--readme", default=None, help="also rewrite this README's headline table (between its "
                   "<!-- headline-table:start --> and <!-- headline-table:end --> lines) from the main job's reports")
    p.add_argument("--validation", default=None,
                   help="a validate run's validation.json (default: <runs>/validation/ or <runs>/../validation/)")
    p.add_argument("--compare", default=None, metavar="DIR",
                   help="an earlier page's reports (e.g. docs/results/archive/<page>): each split beside them, on the "
                        "same trial seeds")
    p.set_defaults(func=_results)

    p = sub.add_parser("grid-eval", help="evaluate a checkpoint on the 24-configuration pouring grid (Table 5.3)")
    p.add_argument("--policy.path", dest="policy_path", required=True,
                   help="checkpoint folder (.../pretrained_model): the particle policy or a LeRobot visual policy "
                        "trained on record-robot-demos data (e.g. diffusion)")
    p.add_argument("--robot", choices=ARMS, default="franka")
    p.add_argument("--protocol", choices=PROTOCOLS, default="full",
                   help="full: the arm grasps the bottle from the table, pours and puts it back (gym_pour's Pour*Full-v0); "
                        "lifted: the bottle starts in the hand, --start-lift up (the thesis' protocol, Pour*-v0)")
    p.add_argument("--configurations", nargs="*", default=None, help="e.g. A1->C1 A2->C2 (default: all 24)")
    p.add_argument("--trials", type=int, default=4, help="seeded trials per configuration (thesis: 4)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--cup", default="original", help="original | white | green | yellow")
    p.add_argument("--bottle", default="original", help="original | tall")
    p.add_argument("--grains", type=int, default=60)
    p.add_argument("--fill", type=float, default=None, metavar="SHARE",
                   help="the bottle's fill level, a share of its grain capacity (0.2..1; instead of --grains)")
    p.add_argument("--pour-amount", type=float, default=1.0, metavar="SHARE",
                   help="the share of the bottle's content asked for (0.1..1; default 1: all of it). Below 1 the env "
                        "adds the camera above the cup; a closed-loop policy (replan_hz > 0) ends its pour at the amount")
    p.add_argument("--perception", choices=["tracker", "segmentation"], default=None,
                   help="how a closed loop (--policy.replan_hz > 0) re-reads the clouds: the pixel tracker on the "
                        "rendered RGB-D frames (default when the policy replans) or each frame's segmentation buffer")
    p.add_argument("--appearance", default="default",
                   help="scene look: default | table_dark | table_texture | background | lighting")
    p.add_argument("--episode-length", type=int, default=None,
                   help=f"control steps (10 Hz) per trial (default: {FULL_EPISODE_STEPS} full, {EPISODE_STEPS} lifted)")
    p.add_argument("--full-episodes", action="store_true",
                   help="run every trial for --episode-length steps (default: a trial ends once the policy's plan is "
                        "executed and the grains stayed settled for 1 s; the record's when_settled then says what "
                        "the trial's outcome was at that point)")
    p.add_argument("--candidates", type=int, default=None, help="M, candidates per plan (default: the checkpoint's)")
    p.add_argument("--no-rotation-correction", action="store_true", help="ablation of thesis Table 5.4")
    p.add_argument("--single-inference", action="store_true", help="one sample, no selection (Table 5.4)")
    p.add_argument("--random-point-order", action="store_true", help="ablation of thesis 5.3.1")
    p.add_argument("--nearest-demonstration", default=None, metavar="PREPARED",
                   help="the non-learned reference: the nearest training demonstrations of the prepared dataset PREPARED "
                        "(the checkpoint's own, e.g. runs/main/prepared) replace the model's candidates; the planner is the same")
    p.add_argument("--start-lift", type=float, default=START_LIFT_M,
                   help="metres the grasped bottle starts above the table (thesis 5.2: the pour starts in the hand; "
                        "0: on the table)")
    p.add_argument("--no-feasibility-filter", action="store_true",
                   help="plan without the arm's kinematics (the thesis' planner; infeasible plans are then not executed)")
    p.add_argument("--policy-override", action="append", metavar="KEY=VALUE",
                   help="override a ParticleDiffusionConfig field for this evaluation (VALUE in JSON); repeatable")
    p.add_argument("--cup-shift", default=None, metavar="JSON",
                   help='perturbation: the cup slides, e.g. \'{"offset_m": [0.05, 0], "at": "tilt_onset"}\' (docs/gym_pour.md)')
    p.add_argument("--grasp-slip", default=None, metavar="JSON",
                   help='perturbation: the bottle slips in the hand, e.g. '
                        '\'{"offset_m": [0, 0, -0.015], "rotation_deg": [0, 10, 0], "at": 30}\' (lifted: scripted), '
                        '\'{"pad_friction": 0.02, "at": "tilt_onset"}\' (full task: the pads turn slippery)')
    p.add_argument("--first-frame-noise", type=float, default=None, metavar="FACTOR",
                   help="perturbation: the first observation's depth noise times FACTOR (e.g. 5)")
    p.add_argument("--position-jitter", type=float, default=None, metavar="METRES",
                   help="objects placed uniformly within this many metres (per axis) of their grid points (default: "
                        "gym_pour's 0.003; up to 0.10: off the grid, anywhere between the grid points)")
    p.add_argument("--placement", choices=["grid", "table", "table_held_out"], default="grid",
                   help="grid: the configurations' grid points (default); table: both objects anywhere on the table but "
                        "its held-out far left corner; table_held_out: the cup in that corner (gym_pour/placement.py). "
                        "A table placement runs the one configuration 'table', --trials times")
    p.add_argument("--obstacle", choices=["box", "bottle", "shelf"], default=None,
                   help="what stands in the way on every trial's table (gym_pour/obstacles.py): a box between the bottle "
                        "and the cup, a second bottle beside the cup, a shelf above the path; the policy sees it as the "
                        "scene cloud (observation.scene_points)")
    p.add_argument("--torch-threads", type=int, default=1,
                   help="torch threads per trial, in every worker alike (a trial's numbers must not depend on how it ran)")
    add_run_options(p)
    p.add_argument("--output", required=True, help="folder for report.json, heatmap.png, table.txt")
    p.set_defaults(func=_grid_eval)
