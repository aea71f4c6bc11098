"""Planning time with the arm's feasibility search on every arm's grid, before and after, in one run.

For each arm (the Franka grid, the Kinova's row 2, the UR5e grid: the main job's splits) and
each configuration x ``--trials`` trial of ``grid-eval``'s seeds, the first ``select_action`` of a
trial (the one that plans: sampling M candidates, selection, corrections, poses and the IK
search over candidates and spins) is timed on the env's start observation, one torch thread as
``grid-eval`` runs its trials. The code of ``--before`` (a commit) and of this checkout run the same
trials, arm by arm in alternation, each in its own process (``before_after.py``) with the same
checkpoint; ``--after-overrides`` / ``--before-overrides`` set policy fields for one side (e.g. the
number of denoising steps the checkpoint was trained with against today's default). The first
plan of a process pays for loading (kernels, the arm's chain) and is not counted.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_plan_times.py \\
        --policy.path runs/main/train/checkpoints/last/pretrained_model --before 51311a8 \\
        [--arms franka kinova ur5e] [--trials 1] [--json docs/results/bench_plan_times.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

# run under each side's PYTHONPATH: bench_feasibility's timing loop, importing that side's lerobot_particle
WORKER = """
import json, sys
sys.path.insert(0, sys.argv[2])
import torch
from bench_feasibility import time_plans

args = json.loads(sys.argv[1])
torch.set_num_threads(1)
rows = time_plans(args["policy_path"], args["arm"], args["overrides"], [tuple(t) for t in args["tasks"]], 0.09)
print("ROWS " + json.dumps(rows))
"""


def summary(rows: list[dict]) -> dict:
    times = [r["plan_s"] for r in rows]
    past = [r["plan_s"] for r in rows if r["tried"] > 1]
    first = [r["plan_s"] for r in rows if r["tried"] == 1]
    return {"trials": len(rows), "median_s": statistics.median(times), "p90_s": float(np.percentile(times, 90)),
            "max_s": max(times), "feasible": sum(r["feasible"] for r in rows),
            "past_first_trials": len(past), "past_first_median_s": statistics.median(past) if past else None,
            "past_first_max_s": max(past) if past else None, "first_median_s": statistics.median(first) if first else None}


def main() -> int:
    from before_after import REPO, python, sides

    from gym_pour.scene import configuration_names
    from lerobot_particle.evaluation.registry import MAIN_JOB
    from lerobot_particle.evaluation.seeds import trial_seed
    from lerobot_particle.provenance import provenance

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy.path", dest="policy_path", required=True)
    p.add_argument("--before", default="51311a8")
    p.add_argument("--arms", nargs="+", default=["franka", "kinova", "ur5e"])
    p.add_argument("--trials", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--before-overrides", default="{}", help="JSON policy fields for the earlier code")
    p.add_argument("--after-overrides", default="{}", help="JSON policy fields for this checkout")
    p.add_argument("--json", default=None)
    args = p.parse_args()
    overrides = {"before": json.loads(args.before_overrides), "after": json.loads(args.after_overrides)}
    splits = {s.robot: s for s in MAIN_JOB.values()}
    stack, code = sides(args.before)
    result = {"arms": {}}
    with stack:
        for arm in args.arms:
            split = splits[arm]
            configurations = split.configurations or configuration_names()
            tasks = [(c, trial_seed(args.seed, c, t)) for c in configurations for t in range(args.trials)]
            result["arms"][arm] = {}
            for name, env, commit in code:
                job = {"policy_path": args.policy_path, "arm": arm, "tasks": tasks, "overrides": overrides[name]}
                proc = subprocess.run([python(), "-c", WORKER, json.dumps(job), str(Path(__file__).resolve().parent)],
                                      env=env, capture_output=True, text=True, cwd=REPO)
                lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("ROWS ")]
                if proc.returncode != 0 or not lines:
                    raise SystemExit(f"{arm} ({name}) failed:\n{proc.stderr[-3000:]}")
                rows = json.loads(lines[-1][5:])
                result["arms"][arm][name] = {"commit": commit, "overrides": overrides[name], **summary(rows), "rows": rows}
                s = result["arms"][arm][name]
                print(f"{arm:7s} {name:6s} median {s['median_s']:.2f} s  p90 {s['p90_s']:.2f}  max {s['max_s']:.2f}  "
                      f"past the first candidate: {s['past_first_trials']} trials, max {s['past_first_max_s'] or 0:.2f} s"
                      f"   feasible {s['feasible']}/{s['trials']}", flush=True)
    result["meta"] = {**provenance(args.seed), "policy_path": args.policy_path, "trials_per_configuration": args.trials,
                      "torch_threads": 1}
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
