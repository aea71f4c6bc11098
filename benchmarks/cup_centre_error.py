"""How far each cup-frame origin (``geometry.CUP_CENTRES``) lies from the true cup axis on the
robot env's first frame, the frame the policy plans from (issue 12).

For every grid configuration and trial seed of ``grid-eval`` (bottle lifted 9 cm), the observed cup
cloud is resampled to N points as the policy does (``geometry.prepare_cloud``) and each origin is
compared with the cup's true position, along the pour direction and across it (centimetres).

    MUJOCO_GL=egl python benchmarks/cup_centre_error.py [--robot franka] [--trials 2] \
        --json docs/results/cup_centre_error.json
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def main(argv=None) -> int:
    import gymnasium as gym

    import gym_pour
    from lerobot_particle import geometry as g
    from lerobot_particle.evaluation.grid import env_id
    from lerobot_particle.evaluation.protocol import ARMS
    from lerobot_particle.evaluation.seeds import trial_seed
    from lerobot_particle.provenance import provenance

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robot", default="franka", choices=ARMS)
    p.add_argument("--trials", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--points", type=int, default=25, help="N, as the policy resamples the cloud")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    env = gym.make(env_id(args.robot), n_grains=10, obs_every=0, start_lift_m=0.09).unwrapped
    rng = np.random.default_rng(args.seed)
    errors = {m: [] for m in g.CUP_CENTRES}
    for name in gym_pour.configuration_names():
        for trial in range(args.trials):
            obs, _ = env.reset(seed=trial_seed(args.seed, name, trial), options={"configuration": name})
            cup_xy = env._pour_cup_first[:2, 3]
            along = np.asarray(env._pour.direction[:2], dtype=np.float64)
            along /= np.linalg.norm(along)
            across = np.array([-along[1], along[0]])
            cloud = g.prepare_cloud(obs["particles.cup"], args.points, rng)
            for method in g.CUP_CENTRES:
                e = g.cup_centre(cloud, method)[:2] - cup_xy
                errors[method].append((float(e @ along), float(e @ across)))
    summary = {}
    for method, rows in errors.items():
        e = 100.0 * np.array(rows)
        summary[method] = {"mean_cm": e.mean(axis=0).tolist(), "rms_cm": np.sqrt((e ** 2).mean(axis=0)).tolist(),
                           "axes": ["along the pour", "across"], "frames": len(rows)}
        print(f"{method:5s} origin - true cup axis, cm (along the pour, across): mean {np.round(e.mean(axis=0), 2)}, "
              f"RMS {np.round(np.sqrt((e ** 2).mean(axis=0)), 2)} over {len(rows)} first frames")
    if args.json:
        meta = {**provenance(args.seed), "robot": args.robot, "trials_per_configuration": args.trials,
                "points": args.points}
        with open(args.json, "w") as fh:
            json.dump({"meta": meta, "summary": summary}, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
