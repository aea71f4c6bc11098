"""Rate and cost of the particle policy's closed loop on this machine.

In a real Franka episode (``--configuration``, seed ``--seed``, the bottle starting in the
hand), measures per observation tick:

- ``observe_ms``: rendering and perceiving one observation (the env with ``obs_every=1``
  against ``obs_every=0``, per step), through the closed loop's perception: the pixel tracker
  on the rendered 240 x 320 RGB-D frames (``--perception tracker``, ``grid-eval``'s closed-loop
  default) or the env's own segmentation (``--perception segmentation``);
- ``servo_ms``: one :class:`~lerobot_particle.planning.closed_loop.PlanServo` tick
  (``observe`` + ``next_action``) on the real clouds;
- ``plan_s``: a full plan from one observation with ``--candidates`` M (sampling, selection,
  correction, poses and the arm's feasibility search), the cost of a re-plan;

and from them the rates the loop reaches: servoing at ``1 / (observe + servo)``, re-planning
at ``1 / (observe + plan)``. The JSON records the machine, commit and load.

``--before REF`` runs the same measurement with the code of the commit REF and with this
checkout, one after the other, each in its own process (``before_after.py``);
``--before-overrides`` / ``--after-overrides`` set policy fields for one side.

    MUJOCO_GL=egl HF_HUB_OFFLINE=1 .venv/bin/python benchmarks/bench_closed_loop.py \\
        --policy.path runs/main/train/checkpoints/last/pretrained_model [--before 51311a8] \\
        --json runs/main/bench_closed_loop.json   (make results: the page's "Speed" section)
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np


def _median_ms(xs) -> float:
    return 1000.0 * statistics.median(xs)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy.path", dest="policy_path", required=True, help="checkpoint (.../pretrained_model)")
    parser.add_argument("--configuration", default="A1->C1")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--candidates", type=int, default=20, help="M per plan")
    parser.add_argument("--plans", type=int, default=5, help="full plans timed")
    parser.add_argument("--steps", type=int, default=60, help="env steps timed per mode")
    parser.add_argument("--perception", choices=("tracker", "segmentation"), default="tracker")
    parser.add_argument("--overrides", default="{}", help="JSON policy fields (this process)")
    parser.add_argument("--before", default=None, help="also measure the code of this commit, in one run")
    parser.add_argument("--before-overrides", default="{}")
    parser.add_argument("--after-overrides", default="{}")
    parser.add_argument("--json", default=None, help="write the measurements here")
    args = parser.parse_args()
    if args.before:
        return _before_after(args)

    import gymnasium as gym
    import torch

    import gym_pour  # noqa: F401
    from lerobot_particle.evaluation.trial import load_policy
    from lerobot_particle.planning.closed_loop import PlanServo
    from lerobot_particle.provenance import provenance

    torch.set_num_threads(1)
    policy, _, _ = load_policy(args.policy_path, {"feasibility_arm": "franka", "num_candidates": args.candidates,
                                                  **json.loads(args.overrides)})

    def make_env(every: int):
        if args.perception == "segmentation" or every == 0:
            return gym.make("gym_pour/PourFranka-v0", configuration=args.configuration, start_lift_m=0.09,
                            action_frame="relative", obs_every=every)
        from lerobot_particle.evaluation.tracked_observation import TRACKER_IMAGE_HW, TrackedObservation

        return TrackedObservation(gym.make("gym_pour/PourFranka-v0", configuration=args.configuration, start_lift_m=0.09,
                                           action_frame="relative", obs_every=every, image_size=TRACKER_IMAGE_HW))

    step_s = {}
    for every in (0, 1):
        env = make_env(every)
        obs, info = env.reset(seed=args.seed)
        hold = np.array([0, 0, 0, 1, 0, 0, 0], dtype=np.float32)
        times = []
        for _ in range(args.steps):
            t = time.perf_counter()
            obs, *_ = env.step(hold)
            times.append(time.perf_counter() - t)
        step_s[every] = statistics.median(times)
        env.close()
    observe_s = max(0.0, step_s[1] - step_s[0])

    env = make_env(1)
    obs, info = env.reset(seed=args.seed)
    state = obs["agent_pos"][None]
    plan_times, plans = [], None
    for k in range(args.plans):
        torch.manual_seed(args.seed + k)
        t = time.perf_counter()
        plans = policy.plan(obs["particles.bottle"][None], obs["particles.cup"][None], ["pour"], robot_state=state)
        plan_times.append(time.perf_counter() - t)
    servo = PlanServo(plans[0].actions, obs["particles.cup"], obs["particles.bottle"], info["T_world_tcp"])
    servo_times = []
    for _ in range(args.steps):
        obs, _, terminated, _, info = env.step(servo.next_action())
        t = time.perf_counter()
        servo.observe(obs["particles.cup"], obs["particles.bottle"], info["T_world_tcp"])
        servo.next_action()
        servo_times.append(time.perf_counter() - t)
        if terminated:
            break
    env.close()
    servo_s = statistics.median(servo_times)
    plan_s = statistics.median(plan_times)
    result = {
        **provenance(args.seed),
        "configuration": args.configuration, "candidates": args.candidates, "cpu_count": os.cpu_count(),
        "perception": args.perception, "overrides": json.loads(args.overrides),
        "num_inference_steps": policy.config.num_inference_steps,
        "load_average": os.getloadavg(), "torch_threads": 1,
        "env_step_ms_obs_every_0": 1000.0 * step_s[0], "env_step_ms_obs_every_1": 1000.0 * step_s[1],
        "observe_ms": 1000.0 * observe_s, "servo_ms": _median_ms(servo_times),
        "plan_s_median": plan_s, "plan_s_all": plan_times,
        "servo_rate_hz": 1.0 / (observe_s + servo_s), "replan_rate_hz": 1.0 / (observe_s + plan_s),
    }
    print(json.dumps({k: v for k, v in result.items() if not isinstance(v, dict)}, indent=2))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    return 0


def _before_after(args) -> int:
    """The measurement with the code of ``args.before`` and with this checkout (see the module doc)."""
    import subprocess

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from before_after import REPO, python, sides

    stack, code = sides(args.before)
    result = {}
    with stack:
        for name, env, commit in code:
            overrides = args.before_overrides if name == "before" else args.after_overrides
            cmd = [python(), str(Path(__file__).resolve()), f"--policy.path={args.policy_path}",
                   f"--configuration={args.configuration}", f"--seed={args.seed}", f"--candidates={args.candidates}",
                   f"--plans={args.plans}", f"--steps={args.steps}", f"--perception={args.perception}",
                   f"--overrides={overrides}"]
            proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=REPO)
            if proc.returncode != 0:
                raise SystemExit(f"{name} failed:\n{proc.stderr[-3000:]}")
            out = proc.stdout
            result[name] = {**json.loads(out[out.index("{"):]), "code": commit}
            r = result[name]
            print(f"{name:6s} ({commit}, {r['num_inference_steps']} denoising steps): observe {r['observe_ms']:.0f} ms, "
                  f"plan {r['plan_s_median']:.3f} s -> replanning at {r['replan_rate_hz']:.2f} Hz", flush=True)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
