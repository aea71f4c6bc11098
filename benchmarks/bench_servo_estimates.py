"""How well the closed loop's estimates see what they correct, on real gym_pour episodes.

The env's oracle pours (Franka, the bottle starting in the hand, 2 mm depth noise at 1 m) are
run with the perturbation each estimate is for, and every frame is compared with the truth:

- the cup: the displacement of the circle fitted to its cloud
  (:func:`~lerobot_particle.geometry.vertical_axis_xy`) and of the cloud's centroid since the
  first frame, against ``info["T_world_cup"]``, with the cup sliding 5 cm at the tilt onset.
  The errors include the frames where the tilted bottle hides part of the cup.
- the bottle in the hand: the slip ``W``
  (:func:`~lerobot_particle.planning.closed_loop.slip_transform`) read before the tilt (the
  hand turned < 20 degrees), once without a slip (noise: what a deadband must exceed) and once
  with a 1.5 cm / 10 degree slip at step 5 (signal).

Writes percentiles (50 / 90 / 100) to ``--json`` with the machine and commit.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_servo_estimates.py --json docs/results/servo_estimates.json
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

CONFIGURATIONS = ("A1->C1", "A2->B1", "B1->C2", "B2->C1")
SLIP = {"offset_m": [0.0, 0.0, -0.015], "rotation_deg": [0.0, 10.0, 0.0], "at": 5}
CUP_SHIFT = {"offset_m": [0.05, 0.0], "at": "tilt_onset"}


def _percentiles(x) -> list[float]:
    return [float(v) for v in np.percentile(np.asarray(x, dtype=float), [50, 90, 100])]


def _oracle_episode(configuration: str, seed: int, options: dict | None):
    import gymnasium as gym

    import gym_pour  # noqa: F401
    from gym_pour.oracle import plan_oracle

    env = gym.make("gym_pour/PourFranka-v0", configuration=configuration, start_lift_m=0.09).unwrapped
    obs, info = env.reset(seed=seed, options=options)
    frames = [(obs, info)]
    for action in plan_oracle(env):
        obs, _, terminated, _, info = env.step(action)
        frames.append((obs, info))
        if terminated:
            break
    env.close()
    return frames


def cup_errors(seeds) -> dict:
    from lerobot_particle import geometry as g

    fit, centroid = [], []
    for k, configuration in enumerate(CONFIGURATIONS):
        frames = _oracle_episode(configuration, seeds[k], {"cup_shift": CUP_SHIFT})
        obs0, info0 = frames[0]
        fit0, mean0 = g.vertical_axis_xy(obs0["particles.cup"])[0], obs0["particles.cup"].mean(0)[:2]
        for obs, info in frames[1:]:
            true = info["T_world_cup"][:2, 3] - info0["T_world_cup"][:2, 3]
            fit.append(np.linalg.norm(g.vertical_axis_xy(obs["particles.cup"])[0] - fit0 - true))
            centroid.append(np.linalg.norm(obs["particles.cup"].mean(0)[:2] - mean0 - true))
    return {"frames": len(fit), "circle_fit_error_m": _percentiles(fit), "centroid_error_m": _percentiles(centroid)}


def slip_readings(seeds, slip: bool) -> dict:
    from lerobot_particle import geometry as g
    from lerobot_particle.planning.closed_loop import slip_transform

    sideways, along, turned = [], [], []
    for k, configuration in enumerate(CONFIGURATIONS):
        frames = _oracle_episode(configuration, seeds[k], {"grasp_slip": SLIP} if slip else None)
        obs0, info0 = frames[0]
        reference, T0 = g.round_object_axis(obs0["particles.bottle"]), info0["T_world_tcp"]
        for step, (obs, info) in enumerate(frames[1:], start=1):
            M = info["T_world_tcp"] @ np.linalg.inv(T0)
            if math.degrees(float(g.rotation_angle(M[:3, :3]))) > 20.0:
                break
            if step <= SLIP["at"] + 2:  # after the slip (and its settling) in both runs alike
                continue
            back = (obs["particles.bottle"] - M[:3, 3]) @ M[:3, :3]
            W = slip_transform(reference, g.round_object_axis(back))
            sideways.append(np.linalg.norm(W[:2, 3]))
            along.append(abs(W[2, 3]))
            turned.append(math.degrees(float(g.rotation_angle(W[:3, :3]))))
    return {"frames": len(sideways), "sideways_m": _percentiles(sideways), "along_axis_m": _percentiles(along),
            "rotation_deg": _percentiles(turned)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=1, help="episode k uses seed + k")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    from lerobot_particle.provenance import provenance

    seeds = [args.seed + k for k in range(len(CONFIGURATIONS))]
    result = {**provenance(args.seed), "configurations": list(CONFIGURATIONS), "seeds": seeds,
              "percentiles": [50, 90, 100], "cup_shift": CUP_SHIFT, "grasp_slip": SLIP,
              "cup": cup_errors(seeds), "bottle_no_slip": slip_readings(seeds, slip=False),
              "bottle_slip": slip_readings(seeds, slip=True)}
    print(json.dumps({k: result[k] for k in ("cup", "bottle_no_slip", "bottle_slip")}, indent=2))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
