"""Where the opening pours: the scripted human's demonstrations against the plans and the arms.

Each grid-eval trial records ``pour_geometry`` (the executed bottle, from the env) and, for the
particle policy, ``plan_pour_geometry`` (the bottle where the plan means it to go: the plan's
displacements applied to the observed start); ``human-eval`` runs the scripted demonstrator of
the training data (``PourHuman-v0``) on the same grid and seeds and records the same. All
are ``gym_pour.pour_geometry`` offsets of the opening from the cup's rim centre at the
deepest tilt. :func:`offset_summary` gives their medians and quartiles for the results page.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .errors import EvaluationError
from .grid import check_run_options, configuration_list, trial_tasks

#: the offsets the page reports (gym_pour.pour_geometry.FIELDS without the step)
OFFSET_FIELDS = ("above_rim_m", "along_pour_m", "lateral_m", "toward_robot_m", "radial_m", "tilt_deg")
HUMAN_ENV_ID = "gym_pour/PourHuman-v0"


def human_trial(env, seed: int, configuration: str, n_grains: int) -> dict:
    """One scripted human demonstration on ``configuration``: its grading and ``pour_geometry``."""
    _, info = env.reset(seed=seed, options={"configuration": configuration, "n_grains": n_grains})
    params = info["demo_params"]
    t0 = time.perf_counter()
    steps, terminated, truncated = 0, False, False
    while not (terminated or truncated):
        _, _, terminated, truncated, info = env.step(env.unwrapped.bottle_pose())  # the action is ignored
        steps += 1
    outcome = "sim_fault" if info.get("sim_fault") else info["outcome"]
    return {"seed": seed, "outcome": outcome, "is_success": bool(info["is_success"]), "grains": info["grains"],
            "steps": steps, "episode_s": time.perf_counter() - t0, "pour_geometry": info["pour_geometry"],
            # what the demonstrator meant to do (gym_pour.human): height above the rim, share of the rim radius short
            "demo_pour_height_m": float(params["pour_height_m"]), "demo_pour_offset_frac": float(params["pour_offset_frac"])}


def human_eval(output_dir, *, configurations: list[str] | None = None, trials: int = 2, seed: int = 0,
               n_grains: int = 60, progress: bool = True) -> dict:
    """The scripted human demonstrator on the grid (trial seeds as ``grid-eval``'s); writes
    ``report.json`` + ``heatmap.png`` into ``output_dir`` and returns the report."""
    import gymnasium as gym

    import gym_pour  # noqa: F401  (registers the envs)

    from ..provenance import provenance
    from .report import table_5_3, write_report

    check_run_options(trials=trials)
    if isinstance(n_grains, bool) or not isinstance(n_grains, int) or n_grains < 1:
        raise EvaluationError(f"grains must be a positive integer, got {n_grains!r}")
    out = Path(output_dir)
    if out.exists() and not out.is_dir():
        raise EvaluationError(f"--output {output_dir}: exists and is not a folder; name a folder for report.json")
    names = configuration_list(configurations)
    tasks = trial_tasks(seed, names, trials)
    env = gym.make(HUMAN_ENV_ID, obs_every=0, image_size=(32, 40))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), desc="human-eval", unit="demo")
    t0 = time.perf_counter()
    records = []
    try:
        for task in tasks:
            records.append({**human_trial(env, task.seed, task.configuration, n_grains),
                            "configuration": task.configuration, "trial": task.trial})
            if bar:
                bar.update(1)
    finally:
        env.close()
        if bar:
            bar.close()
    meta = {**provenance(seed), "robot": "human", "env_id": HUMAN_ENV_ID, "trials_per_cell": trials,
            "n_grains": n_grains, "wall_s": time.perf_counter() - t0,
            "title": f"scripted human demonstrator, seed {seed}",
            "seed_scheme": "trial_seed: sha256 of [seed, configuration, trial], 53 bits (evaluation/seeds.py)"}
    report = write_report(records, out, meta)
    report["table"] = table_5_3(records)
    return report


def offset_summary(trials: list[dict], key: str = "pour_geometry") -> dict | None:
    """Median and quartiles of each offset over the trials that have ``key``, for all of them
    and split by success (None when none has it)."""
    def stats(rows: list[dict]) -> dict:
        out = {"n": len(rows)}
        for f in OFFSET_FIELDS:
            v = np.array([r[f] for r in rows], dtype=float)
            out[f] = ({"median": float(np.median(v)), "q25": float(np.percentile(v, 25)),
                       "q75": float(np.percentile(v, 75))} if len(v) else None)
        return out

    have = [t for t in trials if t.get(key)]
    if not have:
        return None
    return {"all": stats([t[key] for t in have]),
            "success": stats([t[key] for t in have if t.get("is_success")]),
            "failure": stats([t[key] for t in have if not t.get("is_success")])}
