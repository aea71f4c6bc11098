"""The cup-content estimator (``geometry.cup_floor`` / ``fill_volume``) against the simulator's count
of the grains in the cup, on gym_pour's human pours.

Every pour of fill levels x requests x configurations is watched by the camera above the cup
(``cup_depth=True``), every control step, as the closed loop watches it. The calibration
(``geometry.grains_from_calibration``: the grains n at fixed knots of x, the grain volumes under the
surface seen, a line through (0, 0) and them) is fitted, least squares on the relative error, to the
*fit* seed's episodes once their grains settled; so is the older packing form for comparison
(``geometry.grains_from_volume``: n = x (φ − k x)). The errors are reported on the *test* seed's
episodes, every frame and the settled last frame, in grains.

    MUJOCO_GL=egl python benchmarks/bench_cup_content.py --json runs/main/cup_content.json
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

FILLS = (0.25, 0.5, 0.75, 1.0)
REQUESTS = (0.25, 0.5, 0.75, 1.0)
CONFIGURATIONS = ("A1->C1", "C2->B1", "B1->A2")
#: the calibration's knots, grain volumes under the surface seen (x); gym_pour's full bottle, 189 grains, shows 270-290
CALIBRATION_GRAIN_VOLUMES = (40.0, 80.0, 120.0, 160.0, 200.0, 280.0)


def watch_pours(fill: float, requests, configurations, seed: int) -> list[dict]:
    """One human pour per request and configuration at this fill level: per control step the volume
    the estimator reads (m³, NaN: the cup hidden) and the grains really in the cup."""
    import gymnasium as gym

    import gym_pour  # noqa: F401
    from lerobot_particle import geometry as g
    from lerobot_particle.policy.amount import depth_points

    env = gym.make("gym_pour/PourHuman-v0", fill=fill, cup_depth=True, image_size=(120, 160))
    out = []
    for request in requests:
        for name in configurations:
            obs, info = env.reset(seed=seed, options={"configuration": name, "pour_amount": request})
            floor = g.cup_floor(obs["particles.cup"], depth_points(obs["cup_depth"], obs["cup_depth_camera"]))
            volumes, truth, done = [], [], False
            while not done:
                obs, _, term, trunc, info = env.step(env.action_space.sample())
                done = term or trunc
                volumes.append(g.fill_volume(depth_points(obs["cup_depth"], obs["cup_depth_camera"]), floor)[0])
                truth.append(int(info["grains"]["in_cup"]))
            out.append({"fill": fill, "request": request, "configuration": name, "seed": seed, "volume_m3": volumes,
                        "in_cup": truth, "sim_fault": info["sim_fault"]})
    env.close()
    return out


def main(argv=None) -> int:
    from lerobot_particle import geometry as g
    from lerobot_particle.provenance import provenance

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--fit-seed", type=int, default=0)
    p.add_argument("--test-seed", type=int, default=1)
    p.add_argument("--grain-radius", type=float, default=0.005, help="m (gym_pour's chickpeas)")
    p.add_argument("--workers", type=int, default=2, help="processes watching pours at once (1: this one)")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    v_grain = 4.0 / 3.0 * math.pi * args.grain_radius ** 3  # the fit's x: grain volumes under the surface
    seeds = (args.fit_seed, args.test_seed)
    jobs = [(f, REQUESTS, CONFIGURATIONS, seed) for seed in seeds for f in FILLS]
    if args.workers > 1:  # one process per (fill, seed): the pours are independent
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(args.workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            watched = list(pool.map(watch_pours, *zip(*jobs)))
    else:
        watched = [watch_pours(*job) for job in jobs]
    episodes = {seed: [e for job, out in zip(jobs, watched) if job[3] == seed for e in out] for seed in seeds}
    fit = [e for e in episodes[args.fit_seed] if not e["sim_fault"]]
    x = np.array([e["volume_m3"][-1] / v_grain for e in fit if e["in_cup"][-1] > 0])
    y = np.array([e["in_cup"][-1] for e in fit if e["in_cup"][-1] > 0], dtype=float)
    (packing, minus_slope), *_ = np.linalg.lstsq(np.stack([x / y, x * x / y], axis=1), np.ones(len(y)), rcond=None)
    packing, slope = float(packing), float(-minus_slope)
    calibration = g.fit_grains_calibration(x, y, CALIBRATION_GRAIN_VOLUMES)
    test = [e for e in episodes[args.test_seed] if not e["sim_fault"]]

    def errors(grains):
        every = [(grains(v) - n) for e in test for v, n in zip(e["volume_m3"], e["in_cup"]) if np.isfinite(v)]
        last = [(grains(e["volume_m3"][-1]) - e["in_cup"][-1]) for e in test]
        return every, last

    def calibrated(volume):
        return g.grains_from_calibration(volume, args.grain_radius, CALIBRATION_GRAIN_VOLUMES, calibration)
    every, last = errors(calibrated)
    packing_every, packing_last = errors(lambda v: g.grains_from_volume(v, args.grain_radius, packing, slope))
    hidden = sum(1 for e in test for v in e["volume_m3"] if not np.isfinite(v))
    result = {
        **provenance(args.fit_seed), "fit_seed": args.fit_seed, "test_seed": args.test_seed,
        "fills": list(FILLS), "requests": list(REQUESTS), "configurations": list(CONFIGURATIONS),
        "calibration_grain_volumes": list(CALIBRATION_GRAIN_VOLUMES), "calibration_grains": calibration,
        "fit_episodes": len(fit), "test_episodes": len(test),
        "sim_faults": sum(1 for s in episodes.values() for e in s if e["sim_fault"]),
        "median_abs_error_grains_every_frame": float(np.median(np.abs(every))),
        "p90_abs_error_grains_every_frame": float(np.quantile(np.abs(every), 0.9)),
        "median_abs_error_grains_settled": float(np.median(np.abs(last))),
        "max_abs_error_grains_settled": float(np.max(np.abs(last))),
        "mean_error_grains_settled": float(np.mean(last)),
        "packing": packing, "packing_slope": slope,
        "packing_median_abs_error_grains_every_frame": float(np.median(np.abs(packing_every))),
        "packing_median_abs_error_grains_settled": float(np.median(np.abs(packing_last))),
        "frames": len(every), "frames_cup_hidden": hidden,
        "per_episode_settled": [{"fill": e["fill"], "request": e["request"], "configuration": e["configuration"],
                                 "in_cup": e["in_cup"][-1], "estimate": calibrated(e["volume_m3"][-1])}
                                for e in test],
    }
    print(json.dumps({k: v for k, v in result.items() if k != "per_episode_settled"}, indent=2))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
