"""Where each rigid reference (``policy.rigid_motion.RIGID_REFERENCES``) lies on the bottle, read
from the robot env's first frame, and how a grid run's planned pour follows its error (issue 12).

For every grid configuration and trial seed of ``grid-eval`` (bottle lifted 9 cm, 60 grains, so the
first frame is the one the policy planned from), the observed bottle cloud is resampled to N points
as the policy does and each reference is expressed in the bottle's own frame (centimetres: x, y
across the axis, z up it). With ``--report`` (a ``grid-eval`` report.json of those seeds) the
planned opening at the deepest tilt (``plan_pour_geometry``) is regressed on the centroid's error
relative to the cup frame's origin, between configurations (the mean per configuration) and
within them, along the pour, across it and in height; one regression per report given.

    MUJOCO_GL=egl python benchmarks/rigid_reference_error.py [--robot franka] [--trials 4] \
        [--report runs/a/franka_grid/report.json runs/b/franka_grid/report.json] \
        --json docs/results/rigid_reference_error.json
"""

from __future__ import annotations

import argparse
import collections
import json

import numpy as np

AXES = {"along_pour_m": "along the pour", "lateral_m": "across the pour", "above_rim_m": "height"}


def _regression(x: np.ndarray, y: np.ndarray) -> dict:
    """Correlation and least-squares slope of y on x (both metres), with the spreads in cm."""
    if len(x) < 3 or x.std() == 0 or y.std() == 0:
        return {"n": int(len(x))}
    return {"n": int(len(x)), "r": float(np.corrcoef(x, y)[0, 1]), "slope": float(np.polyfit(x, y, 1)[0]),
            "sd_error_cm": float(100 * x.std()), "sd_plan_cm": float(100 * y.std())}


def _regress_report(path: str, rows: list, seed: int) -> dict:
    """The planned openings of one grid report regressed on the first frames' centroid errors."""
    with open(path) as fh:
        report = json.load(fh)
    plans = {(t["configuration"], t["trial"]): t.get("plan_pour_geometry") for t in report["trials"]}
    seeds = {(t["configuration"], t["trial"]): t["seed"] for t in report["trials"]}
    rows = [r for r in rows if plans.get((r["configuration"], r["trial"]))]
    if any(seeds[(r["configuration"], r["trial"])] != r["seed"] for r in rows):
        raise SystemExit(f"{path}: its trial seeds are not this run's (--seed {seed})")
    regress = {}
    print(f"{path} ({report.get('meta', {}).get('policy_path', '?')}):")
    for key, label in AXES.items():
        x = np.array([r["error_m"][key] for r in rows])
        y = np.array([plans[(r["configuration"], r["trial"])][key] for r in rows])
        by = collections.defaultdict(list)
        for r, xi, yi in zip(rows, x, y):
            by[r["configuration"]].append((xi, yi))
        means = np.array([np.mean(v, axis=0) for v in by.values()])
        within = np.array([(xi - np.mean(v, axis=0)[0], yi - np.mean(v, axis=0)[1]) for v in by.values() for xi, yi in v])
        regress[key] = {"between_configurations": _regression(means[:, 0], means[:, 1]),
                        "within_configurations": _regression(within[:, 0], within[:, 1])}
        b, w = regress[key]["between_configurations"], regress[key]["within_configurations"]
        print(f"  planned opening {label:16s} on the centroid's error: between configurations r {b.get('r', 0):+.2f} "
              f"slope {b.get('slope', 0):+.2f}; within r {w.get('r', 0):+.2f} slope {w.get('slope', 0):+.2f}")
    return {"meta": report.get("meta", {}), "trials": len(rows), "regression": regress}


def main(argv=None) -> int:
    import gymnasium as gym
    import torch

    import gym_pour
    from lerobot_particle import geometry as g
    from lerobot_particle.evaluation.grid import env_id
    from lerobot_particle.evaluation.protocol import ARMS
    from lerobot_particle.evaluation.seeds import trial_seed
    from lerobot_particle.policy.rigid_motion import RIGID_REFERENCES, reference_points
    from lerobot_particle.provenance import provenance

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robot", default="franka", choices=ARMS)
    p.add_argument("--trials", type=int, default=4)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--grains", type=int, default=60, help="as the grid run (the grains draw from the same rng)")
    p.add_argument("--points", type=int, default=25, help="N, as the policy resamples the cloud")
    p.add_argument("--cup-centre", default="axis", choices=list(g.CUP_CENTRES), help="the cup frame's origin")
    p.add_argument("--report", nargs="*", default=[], help="grid-eval report.json files on the same seeds to regress")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    env = gym.make(env_id(args.robot), n_grains=args.grains, obs_every=0, start_lift_m=0.09,
                   action_frame="relative").unwrapped
    in_bottle = {m: [] for m in RIGID_REFERENCES}
    rows = []
    for name in gym_pour.configuration_names():
        for trial in range(args.trials):
            seed = trial_seed(args.seed, name, trial)
            obs, info = env.reset(seed=seed, options={"configuration": name})
            Tb, Tc = info["T_world_bottle"], info["T_world_cup"]
            bottle = g.prepare_cloud(obs["particles.bottle"], args.points, None)
            cup = g.prepare_cloud(obs["particles.cup"], args.points, None)
            refs = {m: reference_points(torch.as_tensor(bottle)[None], m)[0].numpy() for m in RIGID_REFERENCES}
            for m, v in refs.items():
                in_bottle[m].append(Tb[:3, :3].T @ (v - Tb[:3, 3]))
            along = np.asarray(env._pour.direction[:2], dtype=np.float64)
            along /= np.linalg.norm(along)
            across = np.array([-along[1], along[0]])
            # the centroid relative to the cup frame's origin, minus the same for the true frames
            e = (refs["centroid"] - g.cup_centre(cup, args.cup_centre)) - (Tb[:3, 3] - Tc[:3, 3])
            rows.append({"configuration": name, "trial": trial, "seed": seed,
                         "error_m": {"along_pour_m": float(e[:2] @ along), "lateral_m": float(e[:2] @ across),
                                     "above_rim_m": float(e[2])}})
    summary = {}
    for m, v in in_bottle.items():
        cm = 100.0 * np.array(v)
        summary[m] = {"mean_cm": cm.mean(axis=0).tolist(), "sd_cm": cm.std(axis=0).tolist(),
                      "rms_across_axis_cm": float(np.sqrt((cm[:, :2] ** 2).sum(axis=1).mean())), "frames": len(v)}
        print(f"{m:8s} reference in the bottle frame, cm (x, y across the axis; z up it): mean "
              f"{np.round(cm.mean(axis=0), 2)}, sd {np.round(cm.std(axis=0), 2)}; RMS off the axis "
              f"{summary[m]['rms_across_axis_cm']:.2f} over {len(v)} first frames")
    out = {"summary": summary}
    out["plan_on_centroid_error"] = {path: _regress_report(path, rows, args.seed) for path in args.report}
    if args.json:
        meta = {**provenance(args.seed), "robot": args.robot, "trials_per_configuration": args.trials,
                "points": args.points, "cup_centre": args.cup_centre, "grains": args.grains}
        with open(args.json, "w") as fh:
            json.dump({"meta": meta, **out}, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
