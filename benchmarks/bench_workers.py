"""Speed-up of ``grid-eval`` from 1 to N local worker processes on the same trials.

Runs the same grid (``--trials`` trials in all, spread evenly over ``--configurations``, default
all 24: 96 trials = the thesis' 24 x 4) once per worker count, times each run end to end (worker
start and policy loading included), checks that every run's report equals the first one's trial
for trial (timing fields aside), and writes the timings with the machine, commit and load to
``--json``. Run it on an otherwise idle machine: the load average before and after is recorded.

    MUJOCO_GL=egl HF_HUB_OFFLINE=1 .venv/bin/python benchmarks/bench_workers.py \\
        --policy.path runs/main/train/checkpoints/last/pretrained_model --trials 96 \\
        --json docs/results/bench_workers.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from lerobot_particle.evaluation.errors import EvaluationError
from lerobot_particle.evaluation.grid import GridEvalConfig, comparable, configuration_list, grid_eval
from lerobot_particle.evaluation.protocol import EPISODE_STEPS
from lerobot_particle.provenance import provenance


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy.path", dest="policy_path", required=True, help="checkpoint (.../pretrained_model)")
    parser.add_argument("--trials", type=int, default=96, help="trials in all (a multiple of the configurations' count)")
    parser.add_argument("--configurations", nargs="*", default=None, help="default: all 24")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="worker counts to time (first: the reference)")
    parser.add_argument("--robot", default="franka", choices=["franka", "kinova"])
    parser.add_argument("--grains", type=int, default=60)
    parser.add_argument("--episode-length", type=int, default=EPISODE_STEPS)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--reports", default=None, help="keep each run's report here (<reports>/workers_<n>/)")
    parser.add_argument("--json", default=None, help="write the result here")
    args = parser.parse_args()

    names = configuration_list(args.configurations)
    if args.trials < 1 or args.trials % len(names):
        raise EvaluationError(f"--trials {args.trials}: expected a positive multiple of the {len(names)} configurations")
    if any(w < 1 for w in args.workers):
        raise EvaluationError(f"--workers {args.workers}: worker counts must be positive")
    per_cell = args.trials // len(names)
    reports_root = Path(args.reports) if args.reports else Path(tempfile.mkdtemp(prefix="bench_workers_"))
    load_before = os.getloadavg()
    runs, reference = [], None
    for workers in args.workers:
        cfg = GridEvalConfig(policy_path=args.policy_path, robot=args.robot, configurations=names, trials=per_cell,
                             seed=args.seed, n_grains=args.grains, episode_length=args.episode_length, workers=workers)
        t0 = time.perf_counter()
        report = grid_eval(cfg, reports_root / f"workers_{workers}", progress=False)
        wall = time.perf_counter() - t0
        # the commit is compared apart: another commit in the checkout during the benchmark is not a worker effect
        seen = comparable(report)
        commit = seen["meta"].pop("commit", None)
        same = None if reference is None else seen == reference
        reference = reference if reference is not None else seen
        episodes = [t["episode_s"] for t in report["trials"]]
        runs.append({"workers": workers, "execution": report["meta"]["execution"], "wall_s": wall,
                     "trials_per_min": 60 * len(episodes) / wall, "median_episode_s": statistics.median(episodes),
                     "success": f"{report['summary']['success']}/{report['summary']['valid_trials']}",
                     "same_report_as_first": same, "commit": commit})
        print(f"{workers} worker(s): {wall:.1f} s for {len(episodes)} trials ({runs[-1]['trials_per_min']:.1f} trials/min, "
              f"median episode {runs[-1]['median_episode_s']:.2f} s)" + ("" if same is None else f"; same report: {same}"),
              flush=True)
    for run in runs:
        run["speedup_vs_first"] = runs[0]["wall_s"] / run["wall_s"]
    result = {"benchmark": "grid-eval worker processes", "policy_path": args.policy_path, "robot": args.robot,
              "trials": args.trials, "configurations": len(names), "trials_per_configuration": per_cell,
              "n_grains": args.grains, "episode_length": args.episode_length, "cpu_count": os.cpu_count(),
              "load_average_before": load_before, "load_average_after": os.getloadavg(), "runs": runs,
              **provenance(args.seed)}
    result["commit_changed_during_benchmark"] = len({run["commit"] for run in runs}) > 1
    print(f"speed-up {args.workers[0]} -> {args.workers[-1]} workers: {runs[-1]['speedup_vs_first']:.2f}x "
          f"({result['machine']}, commit {result['commit']}, load before {load_before[0]:.2f})")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.json}")
    if any(run["same_report_as_first"] is False for run in runs):
        print("error: the reports differ between worker counts", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except EvaluationError as exc:
        print(f"bench_workers: error: {exc}", file=sys.stderr)
        sys.exit(2)
