"""Planning time per trial with the arm's feasibility search (issue target: <= 1.5 s per trial).

For each arm, on the grid-eval start (bottle lifted 9 cm, the same seeds as ``grid-eval``), the
first ``select_action`` of a trial -- the one that plans: sampling M candidates, selection,
poses, and the IK search over candidates and spins -- is timed on the same observations and
torch seeds: without the feasibility search (sampling and planning alone), with it as the
planner's defaults set it (fixed spins, plain IK, the target and floor clearances: the values
are passed explicitly, so a checkpoint written before they were the default is timed with
them too), without the clearances, and with ``feasibility_free_spin``. The difference is
what the feasibility search costs. One untimed plan per variant comes first: the first plan of
a process also pays for loading kernels and the arm's chain (about 0.5 s), once.

    MUJOCO_GL=egl python benchmarks/bench_feasibility.py --policy.path runs/main/train/checkpoints/last/pretrained_model \
        [--arms franka kinova ur5e] [--configurations A2->B1 ...] [--trials 2] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

VARIANTS = {"no_feasibility": {"feasibility_arm": None},
            # the planner's defaults: the hand kept out of the cup, the elbow and wrist off the table
            "feasibility": {"feasibility_target_clearance_m": 0.05, "feasibility_floor_clearance_m": 0.08},
            "feasibility_no_clearances": {"feasibility_target_clearance_m": None, "feasibility_floor_clearance_m": None},
            "feasibility_free_spin": {"feasibility_target_clearance_m": 0.05, "feasibility_floor_clearance_m": 0.08,
                                      "feasibility_free_spin": True}}


def time_plans(policy_path: str, arm: str, variant: dict, tasks, start_lift_m: float) -> list[dict]:
    import gymnasium as gym
    import torch
    from lerobot.envs.utils import preprocess_observation

    import gym_pour  # noqa: F401  (registers the envs)
    from lerobot_particle.evaluation.grid import env_id
    from lerobot_particle.evaluation.trial import _batched, env_kwargs_for_policy, load_policy

    policy, pre, _ = load_policy(policy_path, {"feasibility_arm": arm, **variant})
    rows = []
    # the env grid-eval runs (evaluation/runner.py), 60 grains; tasks[0] twice: the first plan warms up
    for i, (configuration, seed) in enumerate([tasks[0], *tasks]):
        env = gym.make(env_id(arm), configuration=configuration, start_lift_m=start_lift_m, n_grains=60,
                       **env_kwargs_for_policy(policy.config))
        obs, _ = env.reset(seed=seed)
        policy.reset()
        torch.manual_seed(seed)
        batch = preprocess_observation(_batched(obs))
        batch["task"] = [env.unwrapped.task_description]
        batch = pre(batch)
        t0 = time.perf_counter()
        with torch.inference_mode():
            policy.select_action(batch)
        plan_s = time.perf_counter() - t0
        f = policy.last_plans[0].feasibility
        env.close()
        if i == 0:
            continue
        rows.append({"configuration": configuration, "seed": seed, "plan_s": plan_s,
                     "feasible": None if f is None else f.feasible, "tried": None if f is None else f.tried})
    return rows


def main() -> None:
    from lerobot_particle.evaluation.protocol import KINOVA_ROW2
    from lerobot_particle.evaluation.seeds import trial_seed
    from lerobot_particle.provenance import provenance

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy.path", dest="policy_path", required=True)
    parser.add_argument("--arms", nargs="+", default=["franka", "kinova", "ur5e"])
    parser.add_argument("--configurations", nargs="+", default=list(KINOVA_ROW2),
                        help="default: the 6 configurations with both objects in row 2 (every arm reaches them)")
    parser.add_argument("--trials", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--start-lift", type=float, default=0.09)
    parser.add_argument("--json", help="also write the result here")
    args = parser.parse_args()

    import torch

    torch.set_num_threads(1)  # as grid-eval runs its trials
    tasks = [(c, trial_seed(args.seed, c, t)) for c in args.configurations for t in range(args.trials)]
    result = {}
    for arm in args.arms:
        for name, variant in VARIANTS.items():
            rows = time_plans(args.policy_path, arm, variant, tasks, args.start_lift)
            times = [r["plan_s"] for r in rows]
            result[f"{arm}/{name}"] = {
                "median_s": statistics.median(times), "p90_s": float(np.percentile(times, 90)), "max_s": max(times),
                "feasible": sum(bool(r["feasible"]) for r in rows), "trials": len(rows), "rows": rows}
    meta = {**provenance(args.seed), "policy_path": args.policy_path, "torch_threads": 1,
            "configurations": args.configurations, "trials_per_configuration": args.trials}
    print(f"Planning time per trial ({meta['machine']}, commit {meta['commit']}, seed {args.seed}, "
          f"{len(tasks)} trials per arm)")
    for key, r in result.items():
        print(f"  {key:32s} median {r['median_s']:6.2f} s   p90 {r['p90_s']:6.2f} s   max {r['max_s']:6.2f} s"
              f"   feasible {r['feasible']}/{r['trials']}")
    for arm in args.arms:
        base = result[f"{arm}/no_feasibility"]["median_s"]
        for name in ("feasibility", "feasibility_no_clearances", "feasibility_free_spin"):
            print(f"  {arm}: the {name} search costs {result[f'{arm}/{name}']['median_s'] - base:+.2f} s (median)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"meta": meta, "result": result}, fh, indent=2)


if __name__ == "__main__":
    main()
