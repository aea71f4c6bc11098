"""Where the pour offset arises: the same checkpoint planning from the human env's pour-start
frame (the training data's distribution) and from the robot env's first frame, against where
the scripted human poured on the same seed, plus the raw generated tilt of every candidate.

    python benchmarks/pour_offset_sources.py --policy.path runs/main/train/checkpoints/last/pretrained_model \
        --output docs/results/pour_offset_sources.json [--policy-override execution_free_spin=true]

Per configuration (the grid's trial-0 seeds): ``truth`` the human's opening at its deepest tilt
(``info["pour_geometry"]``); ``plan_human_frame`` / ``plan_robot_frame`` the planned bottle
(no feasibility filter: the model and planner alone); ``generated_tilt_deg`` the deepest tilt
of the raw selected candidate (Kabsch from its first frame, before smoothing and correction)
and the median over all M candidates; ``truth_end_tilt_deg`` where the human's pour phase ends.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

FIELDS = ("tilt_deg", "above_rim_m", "along_pour_m", "toward_robot_m", "lateral_m", "radial_m")


def generated_tilts_deg(candidates) -> np.ndarray:
    """(M,) deepest tilt (deg) of each candidate track (M, T, N, 3): its Kabsch rotation from
    the first frame applied to the upright axis."""
    from lerobot_particle.geometry.rigid import kabsch_batch

    out = []
    for track in np.asarray(candidates, dtype=np.float64):
        R, _ = kabsch_batch(np.repeat(track[:1], len(track), 0), track)
        out.append(float(np.degrees(np.arccos(np.clip(R[:, 2, 2], -1.0, 1.0))).max()))
    return np.array(out)


def main(argv=None) -> int:
    import gymnasium as gym
    import torch

    import gym_pour
    from lerobot_particle.evaluation.seeds import trial_seed
    from lerobot_particle.evaluation.trial import load_policy
    from lerobot_particle.provenance import provenance

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--policy.path", dest="policy_path", required=True)
    p.add_argument("--policy-override", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--output", default=None, help="JSON file (default: print only)")
    args = p.parse_args(argv)
    overrides = {k: json.loads(v) for k, _, v in (o.partition("=") for o in args.policy_override)}
    policy, _, _ = load_policy(args.policy_path, overrides)
    human = gym.make("gym_pour/PourHuman-v0", n_grains=10, obs_every=1).unwrapped
    robot = gym.make("gym_pour/PourFranka-v0", n_grains=10, obs_every=0, start_lift_m=0.09).unwrapped
    rows = []
    for name in gym_pour.configuration_names():
        seed = trial_seed(args.seed, name, 0)
        obs, info = human.reset(seed=seed, options={"configuration": name})
        start, end = info["phase_boundaries"]["pour"]
        while human.step_count < start:  # to where the demonstrations' pour phase starts
            obs, _, _, _, info = human.step(human.bottle_pose())
        T_start = info["T_world_bottle"]
        torch.manual_seed(seed)
        plan = policy.plan(obs["particles.bottle"][None], obs["particles.cup"][None], "pour")[0]
        P = plan.poses_world
        from_human = human.pour_offset_of(P @ np.linalg.inv(P[0]) @ T_start)
        tilts = generated_tilts_deg(plan.candidates)
        while human.step_count < end:
            obs, _, _, _, info = human.step(human.bottle_pose())
        truth_end_tilt = float(np.degrees(np.arccos(np.clip(info["T_world_bottle"][2, 2], -1.0, 1.0))))
        terminated = truncated = False
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = human.step(human.bottle_pose())
        truth = info["pour_geometry"]
        obs, info = robot.reset(seed=seed, options={"configuration": name})
        torch.manual_seed(seed)
        plan_r = policy.plan(obs["particles.bottle"][None], obs["particles.cup"][None], "pour")[0]
        P = plan_r.poses_world
        from_robot = robot.pour_offset_of(P @ np.linalg.inv(P[0]) @ info["T_world_bottle"])
        rows.append({"configuration": name, "seed": seed, "truth": truth, "truth_end_tilt_deg": truth_end_tilt,
                     "plan_human_frame": from_human, "plan_robot_frame": from_robot,
                     "generated_tilt_deg": {"selected": float(tilts[plan.plan.index]),
                                            "median_of_candidates": float(np.median(tilts))}})
        print(f"{name}: human {truth['tilt_deg']:.0f} deg (phase end {truth_end_tilt:.0f}), generated "
              f"{tilts[plan.plan.index]:.0f} (median of M {np.median(tilts):.0f}); opening from the cup axis: human "
              f"{100 * truth['radial_m']:.1f} cm, plan {100 * from_human['radial_m']:.1f} (human frame) / "
              f"{100 * from_robot['radial_m']:.1f} cm (robot frame)", flush=True)
    summary = {key: {f: float(np.median([r[key][f] for r in rows])) for f in FIELDS}
               for key in ("truth", "plan_human_frame", "plan_robot_frame")}
    summary["truth_end_tilt_deg"] = float(np.median([r["truth_end_tilt_deg"] for r in rows]))
    summary["generated_tilt_deg"] = {k: float(np.median([r["generated_tilt_deg"][k] for r in rows]))
                                     for k in ("selected", "median_of_candidates")}
    print(json.dumps(summary, indent=1))
    if args.output:
        out = {"meta": {**provenance(args.seed), "policy_path": args.policy_path, "overrides": overrides,
                        "command": "python benchmarks/pour_offset_sources.py " + " ".join(sys.argv[1:] if argv is None else argv)},
               "summary": summary, "rows": rows}
        Path(args.output).parent.mkdir(parents=True, exist_ok=True)
        Path(args.output).write_text(json.dumps(out, indent=1, default=float))
    human.close()
    robot.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
