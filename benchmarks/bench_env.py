"""gym_pour benchmarks: simulation speed (x real time), rendering cost per observation, and
the oracle over the configuration grid.

    MUJOCO_GL=egl python benchmarks/bench_env.py speed            # x real time per env, 60 grains
    MUJOCO_GL=egl python benchmarks/bench_env.py oracle --seeds 2 --workers 2 [--arms franka kinova] [--start-lift 0.09]

The oracle grid runs episodes with obs_every=0 (the scripted pour needs no observations) in
`--workers` processes; 24 configurations x 4 seeds x 2 arms = 192 episodes. ``--start-lift``:
the bottle starts grasped this high (m) above its grid point, as in ``grid-eval`` (0.09).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np

import gym_pour
from gym_pour.oracle import plan_oracle, run_oracle
from gym_pour.tasks import task_for


def bench_speed(n_grains: int = 60):
    out = {}
    for env_id in gym_pour.ENV_IDS:
        for obs_every in (0, 1):
            env = gym.make(env_id, n_grains=n_grains, obs_every=obs_every)
            u = env.unwrapped
            obs, info = env.reset(seed=0, options={"configuration": "A2->C2"})
            acts = plan_oracle(u) if u.robot is not None else None
            t = time.perf_counter()
            n = 0
            while True:
                a = acts[min(n, len(acts) - 1)] if acts is not None else env.action_space.sample()
                obs, r, term, trunc, info = env.step(a)
                n += 1
                if term or trunc or (acts is not None and n >= len(acts)):
                    break
            wall = time.perf_counter() - t
            out[f"{env_id} obs_every={obs_every}"] = {
                "sim_s": round(info["time_s"], 2), "wall_s": round(wall, 2),
                "x_real_time": round(info["time_s"] / wall, 2), "outcome": info["outcome"]}
            print(out[f"{env_id} obs_every={obs_every}"], env_id, obs_every, flush=True)
            # rendering cost of one observation (RGB + depth + segmentation, lifting)
            t = time.perf_counter()
            for _ in range(20):
                u._observe(np.random.default_rng(0))
            out[f"{env_id} observation_ms"] = round((time.perf_counter() - t) / 20 * 1e3, 1)
            env.close()
    return out


def _oracle_job(args):
    arm, cfg, seed, n_grains, start_lift_m = args
    env = gym.make(task_for(arm).env_id, n_grains=n_grains, obs_every=0)
    t = time.perf_counter()
    info = run_oracle(env, seed=seed, options={"configuration": cfg, "start_lift_m": start_lift_m})
    env.close()
    return {"arm": arm, "configuration": cfg, "seed": seed, "outcome": info["outcome"],
            "is_success": bool(info["is_success"]), "grains": info["grains"], "infeasible": info["infeasible"],
            "collision": info["collision"], "sim_fault": info["sim_fault"], "wall_s": round(time.perf_counter() - t, 2)}


def bench_oracle(arms, seeds, workers, n_grains, configs=None, start_lift_m=0.0):
    configs = configs or gym_pour.configuration_names()
    jobs = [(a, c, s, n_grains, start_lift_m) for a in arms for c in configs for s in range(seeds)]
    t = time.perf_counter()
    if workers > 1:
        import multiprocessing as mp
        with mp.get_context("spawn").Pool(workers) as pool:
            rows = []
            for r in pool.imap_unordered(_oracle_job, jobs):
                rows.append(r)
                print(json.dumps(r), flush=True)
    else:
        rows = []
        for j in jobs:
            rows.append(_oracle_job(j))
            print(json.dumps(rows[-1]), flush=True)
    wall = time.perf_counter() - t
    summary = {}
    for a in arms:
        mine = [r for r in rows if r["arm"] == a]
        feas = [r for r in mine if not r["infeasible"]]
        summary[a] = {"episodes": len(mine), "feasible": len(feas),
                      "success_feasible": sum(r["is_success"] for r in feas),
                      "success_all": sum(r["is_success"] for r in mine),
                      "infeasible": sorted({f'{r["configuration"]}:{r["infeasible"]}' for r in mine if r["infeasible"]}),
                      "faults": [r for r in mine if r["sim_fault"]]}
    summary["wall_s"] = round(wall, 1)
    print(json.dumps(summary, indent=1))
    return rows, summary


if __name__ == "__main__":
    p = argparse.ArgumentParser()
    p.add_argument("what", choices=["speed", "oracle"])
    p.add_argument("--arms", nargs="+", default=["franka", "kinova"])
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--grains", type=int, default=60)
    p.add_argument("--configs", nargs="*", default=None)
    p.add_argument("--start-lift", type=float, default=0.0,
                   help="oracle: the bottle starts this high above its grid point (m); grid-eval's start is 0.09")
    p.add_argument("--out", default=None, help="write the JSON rows/summary here")
    a = p.parse_args()
    if a.what == "speed":
        res = bench_speed(a.grains)
        print(json.dumps(res, indent=1))
    else:
        rows, summary = bench_oracle(a.arms, a.seeds, a.workers, a.grains, a.configs, a.start_lift)
        res = {"rows": rows, "summary": summary}
    if a.out:
        from lerobot_particle.provenance import provenance

        meta = {**provenance(), "command": "python benchmarks/bench_env.py " + " ".join(sys.argv[1:])}
        with open(a.out, "w") as f:
            json.dump({"meta": meta, **res}, f, indent=1)
