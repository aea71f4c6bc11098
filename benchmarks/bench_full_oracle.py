"""The full task's oracle (gym_pour.oracle.run_oracle_full) over every arm's grid: is every
configuration solvable with physical grasps, and is the grade sane?

    cd benchmarks && MUJOCO_GL=egl python bench_full_oracle.py --seeds 0 1 --out ../runs/main/full_task_oracle.json
    # two processes on two cores: --arms franka and --arms kinova ur5e, the second with --append

Per arm (Pour*Full-v0, 60 grains, obs_every=0) and seed, the 24 configurations: the outcome, the
pour's success, the bottle put back upright, the whole task's success, the hold (slip, drops) and
the feasibility verdict. Machine, commit and wall time go to the JSON; with ``--append`` the arms
join those of an existing ``--out`` (run by the same commit).

"Its grid" (``grid``): the configurations the main job evaluates the arm on (the Kinova's row 2,
thesis 5.6; all 24 for the others); every configuration run is kept in the file.
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
from bench_sim_faults import git_commit, machine

import gym_pour
from gym_pour.oracle import run_oracle_full
from gym_pour.tasks import task_for
from lerobot_particle.evaluation.protocol import KINOVA_ROW2


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--arms", nargs="+", default=["franka", "kinova", "ur5e"], choices=["franka", "kinova", "ur5e"])
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    p.add_argument("--configurations", nargs="*", default=None, help="default: all 24")
    p.add_argument("--out", default=None)
    p.add_argument("--append", action="store_true", help="add the arms to --out's (same commit)")
    a = p.parse_args()
    configs = a.configurations or gym_pour.configuration_names()
    res = {"what": "the full task's oracle per arm, seed and configuration (60 grains)", "commit": git_commit(),
           "machine": machine(), "seeds": a.seeds, "arms": {}}
    t0 = time.perf_counter()
    for arm in a.arms:
        env = gym.make(task_for(arm, "full").env_id, obs_every=0)
        rows = []
        for seed in a.seeds:
            for cfg in configs:
                t = time.perf_counter()
                info = run_oracle_full(env, seed=seed, options={"configuration": cfg})
                outcome = "infeasible" if info.get("infeasible") else info["outcome"]
                rows.append({"seed": seed, "configuration": cfg, "outcome": outcome, "is_success": info["is_success"]
                             and not info.get("infeasible"), "placed_upright": info["placed_upright"],
                             "task_success": info["task_success"] and not info.get("infeasible"),
                             "hold": info["hold"], "infeasible": info.get("infeasible", ""),
                             "collision": info.get("collision", ""), "grains": info["grains"],
                             "yaw_offset_deg": round(info.get("oracle_yaw_offset_deg", 0.0), 1),
                             "sim_s": round(info["time_s"], 2), "wall_s": round(time.perf_counter() - t, 2)})
                r = rows[-1]
                print(arm, seed, cfg, r["outcome"], r["placed_upright"], r["task_success"], r["hold"], r["infeasible"],
                      flush=True)
        env.close()
        grid = KINOVA_ROW2 if arm == "kinova" else tuple(gym_pour.configuration_names())
        on_grid = [r for r in rows if r["configuration"] in grid]
        n = len(rows)
        res["arms"][arm] = {"summary": {
            "grid": list(grid), "grid_episodes": len(on_grid), "grid_task_success": sum(r["task_success"] for r in on_grid),
            "grid_task_success_rate": round(sum(r["task_success"] for r in on_grid) / max(len(on_grid), 1), 4),
            "episodes": n, "pour_success": sum(r["is_success"] for r in rows),
            "placed_upright": sum(r["placed_upright"] for r in rows),
            "task_success": sum(r["task_success"] for r in rows),
            "task_success_rate": round(sum(r["task_success"] for r in rows) / n, 4),
            "max_slip_m": max(r["hold"]["slip_m"] for r in rows), "max_slip_deg": max(r["hold"]["slip_deg"] for r in rows),
            "outcomes": {o: sum(r["outcome"] == o for r in rows) for o in sorted({r["outcome"] for r in rows})}},
            "episodes": rows}
        print(arm, json.dumps(res["arms"][arm]["summary"]), flush=True)
    res["wall_s"] = round(time.perf_counter() - t0, 1)
    if a.out and a.append and os.path.isfile(a.out):
        with open(a.out) as f:
            earlier = json.load(f)
        if earlier.get("commit") != res["commit"]:
            p.error(f"--append: {a.out} was written at {earlier.get('commit')}, this is {res['commit']}")
        earlier["arms"].update(res["arms"])
        earlier["wall_s"] = round(earlier.get("wall_s", 0) + res["wall_s"], 1)
        res = earlier
    if a.out:
        os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
        with open(a.out, "w") as f:
            json.dump(res, f, indent=1)
    print(json.dumps({arm: v["summary"] for arm, v in res["arms"].items()}, indent=1))


if __name__ == "__main__":
    main()
