"""Simulation faults under random actions, and the simulation speed.

    MUJOCO_GL=egl python benchmarks/bench_sim_faults.py --episodes 200 --steps 50 \\
        --out docs/results/sim_faults.json [--arms franka kinova] [--before OLD.json]

Per arm, episodes with seeds 0..N-1: configuration = seed % 24, reset(seed=seed), then `--steps`
actions drawn uniformly from the action space (action_space.seed(seed); a new bottle pose
anywhere in the workspace, any orientation, every 0.1 s), stopping at termination. Counted:

- `sim_fault`: the env's own detector (grading.FaultMonitor, every 4 ms);
- `wall_escapes`: an independent check in this script, at every 2 ms physics step: a grain
  seen inside the cavity of the bottle or the cup (container frame) that is later outside the
  wall (centre beyond the local outer radius + one grain radius, below the rim, or under the
  bottom) without having passed the opening (above the rim minus one radius) in between;
- the deepest grain-wall penetration (MuJoCo contact distance between a grain and a bottle or
  cup geom), the bottle's largest linear and angular speed.

Speed (physics only, as bench_env.py speed): one oracle pour, configuration A2->C2, 60 grains,
obs_every=0, `--speed-repeats` times per arm; the real-time factor = simulated time / wall
time (and / process CPU time, less sensitive to other jobs on a shared machine); median.

`--protocol full`: the full task (Pour*Full-v0): uniform samples of its (8,) action, the TCP's pose and
the gripper; the speed is one full-task oracle episode (reset included). `--append` adds the arms to
an existing `--out` of the same commit and protocol (two processes on two cores).

`--before OLD.json` embeds an earlier run of this script (e.g. on the code before the motion
limits, from `git archive <commit> envs`) as "before". `--commit` overrides the recorded commit.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import mujoco
import numpy as np

import gym_pour
from gym_pour import scene
from gym_pour.oracle import plan_oracle, run_oracle_full
from gym_pour.tasks import task_for
from gym_pour.transforms import inv_T, transform_points

GRAIN_R = scene.GRAIN_RADIUS_M


class WallEscapeCheck:
    """The independent per-physics-step check (see the module docstring)."""

    def __init__(self, u):
        self.u = u
        sim = u._sim
        lab = sim.geom_label
        self.grain_geom = lab == scene.LABELS["grain"]
        self.container_geom = (lab == scene.LABELS["bottle"]) | (lab == scene.LABELS["cup"])
        self.state = {}
        self.escapes = 0
        self.first = None
        self.penetration_m = 0.0
        self.v_max = self.w_max = 0.0

    def _containers(self):
        sim = self.u._sim
        b, c = sim.bottle_spec, sim.cup_spec
        return (("bottle", sim.T_world_bottle(), b.inner_radius_at, b.wall_m, b.height_m),
                ("cup", sim.T_world_cup, c.inner_radius_at, c.wall_m, c.height_m))

    def __call__(self):
        sim, d = self.u._sim, self.u._sim.data
        P = d.xpos[sim.grain_body]
        for name, T, r_in, wall, top in self._containers():
            p = transform_points(inv_T(T), P)
            r, z = np.hypot(p[:, 0], p[:, 1]), p[:, 2]
            ri = r_in(z)
            inside = (r < ri) & (z > wall) & (z < top - GRAIN_R)
            st = self.state.setdefault(name, [np.zeros(len(P), bool), np.zeros(len(P), bool)])
            seen, over_top = st
            seen |= inside
            over_top &= ~inside
            over_top |= ~inside & (z > top - GRAIN_R)
            out = (((r > ri + wall + GRAIN_R) & (z > -GRAIN_R) & (z < top - 2 * GRAIN_R))
                   | ((z < -GRAIN_R) & (z > -0.05) & (r < ri)))
            esc = seen & ~over_top & out
            if esc.any():
                self.escapes += int(esc.sum())
                self.first = self.first or f"{name}:{self.u.step_count}"
                seen &= ~esc
        n = d.ncon
        if n:
            g1, g2, dist = d.contact.geom1[:n], d.contact.geom2[:n], d.contact.dist[:n]
            gc = ((self.grain_geom[g1] & self.container_geom[g2]) | (self.grain_geom[g2] & self.container_geom[g1]))
            if gc.any():
                self.penetration_m = max(self.penetration_m, float(-dist[gc].min()))
        v6 = np.zeros(6)
        mujoco.mj_objectVelocity(sim.model, d, mujoco.mjtObj.mjOBJ_BODY, sim.bottle_body, v6, 0)
        self.w_max = max(self.w_max, float(np.linalg.norm(v6[:3])))
        self.v_max = max(self.v_max, float(np.linalg.norm(v6[3:])))


def random_episode(env, seed: int, steps: int) -> dict:
    u = env.unwrapped
    cfg = gym_pour.configuration_names()[seed % 24]
    env.reset(seed=seed, options={"configuration": cfg})
    env.action_space.seed(seed)
    check = WallEscapeCheck(u)
    physics_step = u._physics_step

    def checked_step(hold=False):
        physics_step(hold)
        if not hold:
            check()

    u._physics_step = checked_step
    t, c = time.perf_counter(), time.process_time()
    k, info = 0, {}
    while k < steps:
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        k += 1
        if term:
            break
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    u._physics_step = physics_step
    return {"seed": seed, "configuration": cfg, "steps": k, "sim_fault": info["sim_fault"],
            "wall_escapes": check.escapes, "first_escape": check.first or "",
            "penetration_mm": round(1e3 * check.penetration_m, 2), "bottle_v_max_m_s": round(check.v_max, 3),
            "bottle_w_max_rad_s": round(check.w_max, 2), "speed_limited_steps": info.get("speed_limited_steps"),
            "infeasible": info.get("infeasible", ""), "sim_s": round(info["time_s"], 3), "wall_s": round(wall, 3),
            "cpu_s": round(cpu, 3)}


def oracle_speed(arm: str, repeats: int, protocol: str = "lifted") -> dict:
    env = gym.make(task_for(arm, protocol).env_id, n_grains=60, obs_every=0)
    rt_wall, rt_cpu, info = [], [], {}
    for _ in range(repeats):
        if protocol == "full":  # the whole task: reach, grasp, pour, put back, release (the reset timed with it)
            t, c = time.perf_counter(), time.process_time()
            info = run_oracle_full(env, seed=0, options={"configuration": "A2->C2"}, extra_steps=0)
        else:
            env.reset(seed=0, options={"configuration": "A2->C2"})
            acts = plan_oracle(env)
            t, c = time.perf_counter(), time.process_time()
            for a in acts:
                obs, r, term, trunc, info = env.step(a)
        wall, cpu = time.perf_counter() - t, time.process_time() - c
        rt_wall.append(info["time_s"] / wall)
        rt_cpu.append(info["time_s"] / cpu)
    env.close()
    return {"what": f"oracle {'full task' if protocol == 'full' else 'pour'} A2->C2, 60 grains, obs_every=0, seed 0",
            "sim_s": round(info["time_s"], 2),
            "x_real_time_wall": round(statistics.median(rt_wall), 2), "x_real_time_cpu": round(statistics.median(rt_cpu), 2),
            "runs_wall": [round(x, 2) for x in rt_wall], "runs_cpu": [round(x, 2) for x in rt_cpu],
            "outcome": info["outcome"]}


def machine() -> dict:
    """The CPU by name and by family / model (one name covers generations whose floating point differs)."""
    model = ""
    try:
        with open("/proc/cpuinfo") as f:
            info = dict(ln.split(":", 1) for ln in f.read().split("\n\n")[0].splitlines() if ":" in ln)
        info = {k.strip(): v.strip() for k, v in info.items()}
        model = info.get("model name", "")
        if "cpu family" in info and "model" in info:
            model += f" (family {info['cpu family']}, model {info['model']})"
    except OSError:
        pass
    return {"node": platform.node(), "cpu": model, "cpu_count": os.cpu_count(), "platform": platform.platform(),
            "python": platform.python_version(), "mujoco": mujoco.__version__, "numpy": np.__version__,
            "load_average_start": [round(x, 2) for x in os.getloadavg()]}


def git_commit() -> str:
    here = os.path.dirname(os.path.abspath(__file__))
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=here, capture_output=True, text=True,
                             check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "envs"], cwd=os.path.dirname(here),
                               capture_output=True, text=True).stdout.strip()
        return rev + ("-dirty(envs)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def summary(rows: list) -> dict:
    n = len(rows)
    faults = [r for r in rows if r["sim_fault"]]
    esc = [r for r in rows if r["wall_escapes"]]
    kinds = {}
    for r in faults:
        k = r["sim_fault"].split(":")[0]
        kinds[k] = kinds.get(k, 0) + 1
    pen = [r["penetration_mm"] for r in rows]
    return {"episodes": n, "sim_faults": len(faults), "sim_fault_rate": round(len(faults) / max(n, 1), 4),
            "sim_fault_kinds": kinds, "episodes_with_wall_escape": len(esc), "wall_escapes": sum(r["wall_escapes"] for r in rows),
            "wall_escape_rate": round(len(esc) / max(n, 1), 4),
            "penetration_mm_max": max(pen), "penetration_mm_median": statistics.median(pen),
            "bottle_v_max_m_s": max(r["bottle_v_max_m_s"] for r in rows),
            "bottle_v_median_of_max_m_s": statistics.median(r["bottle_v_max_m_s"] for r in rows),
            "bottle_w_max_rad_s": max(r["bottle_w_max_rad_s"] for r in rows),
            "steps_total": sum(r["steps"] for r in rows), "sim_s_total": round(sum(r["sim_s"] for r in rows), 1),
            "wall_s_total": round(sum(r["wall_s"] for r in rows), 1),
            "x_real_time_instrumented_wall": round(sum(r["sim_s"] for r in rows) / max(sum(r["wall_s"] for r in rows), 1e-9), 2),
            "x_real_time_instrumented_cpu": round(sum(r["sim_s"] for r in rows) / max(sum(r["cpu_s"] for r in rows), 1e-9), 2)}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--arms", nargs="+", default=["franka", "kinova"], choices=["franka", "kinova", "ur5e"])
    p.add_argument("--protocol", choices=["lifted", "full"], default="lifted",
                   help="full: the Pour*Full-v0 tasks (TCP pose + gripper actions, the bottle free on the table)")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--steps", type=int, default=50, help="actions per episode (10 Hz: 50 = 5 s)")
    p.add_argument("--grains", type=int, default=60)
    p.add_argument("--speed-repeats", type=int, default=3)
    p.add_argument("--out", default=None)
    p.add_argument("--before", default=None, help="an earlier run's JSON to embed as 'before'")
    p.add_argument("--commit", default=None)
    p.add_argument("--append", action="store_true",
                   help="add this run's arms (and speeds) to --out's, written by the same commit and protocol")
    a = p.parse_args()
    if a.episodes < 1 or a.steps < 1 or a.speed_repeats < 0:
        p.error("--episodes and --steps must be >= 1, --speed-repeats >= 0")
    res = {"what": "random-action episodes per arm: uniform samples of the action space every 0.1 s",
           "commit": a.commit or git_commit(), "gym_pour": os.path.dirname(gym_pour.__file__), "machine": machine(),
           "args": {"episodes": a.episodes, "steps": a.steps, "grains": a.grains, "seeds": f"0..{a.episodes - 1}",
                    "configuration": "seed % 24", "protocol": a.protocol}, "arms": {}, "speed": {}}
    t0 = time.perf_counter()
    for arm in a.arms:
        env = gym.make(task_for(arm, a.protocol).env_id, n_grains=a.grains, obs_every=0)
        rows = []
        for seed in range(a.episodes):
            rows.append(random_episode(env, seed, a.steps))
            r = rows[-1]
            print(arm, seed, r["configuration"], r["steps"], r["sim_fault"] or "-", "escapes", r["wall_escapes"],
                  f"pen {r['penetration_mm']} mm v {r['bottle_v_max_m_s']} w {r['bottle_w_max_rad_s']}", flush=True)
        env.close()
        res["arms"][arm] = {"summary": summary(rows), "episodes": rows}
        print(arm, json.dumps(res["arms"][arm]["summary"]), flush=True)
    for arm in a.arms:
        if a.speed_repeats:
            res["speed"][arm] = oracle_speed(arm, a.speed_repeats, a.protocol)
            print(arm, "speed", res["speed"][arm], flush=True)
    res["machine"]["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    res["wall_s"] = round(time.perf_counter() - t0, 1)
    if a.before:
        with open(a.before) as f:
            before = json.load(f)
        res["before"] = {k: before[k] for k in ("commit", "gym_pour", "machine", "args", "speed", "wall_s") if k in before}
        res["before"]["arms"] = {arm: {"summary": v["summary"]} for arm, v in before.get("arms", {}).items()}
    if a.out and a.append and os.path.isfile(a.out):
        with open(a.out) as f:
            earlier = json.load(f)
        if (earlier.get("commit"), earlier["args"].get("protocol", "lifted"), earlier["args"]["steps"]) != (
                res["commit"], a.protocol, a.steps):
            p.error(f"--append: {a.out} is another commit, protocol or episode length; write a new file")
        earlier["arms"].update(res["arms"])
        earlier["speed"].update(res["speed"])
        earlier["wall_s"] = round(earlier.get("wall_s", 0) + res["wall_s"], 1)
        if "before" in res:
            earlier["before"] = res["before"]
        res = earlier
    if a.out:
        os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
        with open(a.out, "w") as f:
            json.dump(res, f, indent=1)
    print(json.dumps({arm: v["summary"] for arm, v in res["arms"].items()}, indent=1))
    print(json.dumps(res["speed"], indent=1))


if __name__ == "__main__":
    main()
