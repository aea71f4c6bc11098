"""The registered tasks (ids, agents, episode lengths) and the reset options of a PourEnv."""

from __future__ import annotations

import dataclasses

import numpy as np
from gymnasium.envs.registration import register

from . import scene
from .errors import PourEnvError

TASK_DESCRIPTION = "Pour the grains from the bottle into the cup."
# robot envs: 15 s at 10 Hz, the oracle pour (8.7 s, up to 10.4 s with an OracleVariation)
# and time for the grains to settle
DEFAULT_EPISODE_STEPS = 150
# 12 s at 10 Hz: longer than any demonstration the planner draws (at most 10.3 s); the human
# env terminates when its demonstration ends
HUMAN_EPISODE_STEPS = 120


@dataclasses.dataclass(frozen=True)
class Task:
    """A registered env: `name` (e.g. "PourFranka-v0"), `robot` (None: the human
    demonstrator) and its TimeLimit in steps."""

    name: str
    robot: str | None
    max_episode_steps: int

    @property
    def env_id(self) -> str:
        return f"gym_pour/{self.name}"


TASKS = (Task("PourFranka-v0", "franka", DEFAULT_EPISODE_STEPS),
         Task("PourKinova-v0", "kinova", DEFAULT_EPISODE_STEPS),
         Task("PourHuman-v0", None, HUMAN_EPISODE_STEPS))
ENV_IDS = tuple(t.env_id for t in TASKS)


def task_for(robot) -> Task:
    """The task of an agent: None (human), "franka" or "kinova"."""
    for t in TASKS:
        if t.robot == robot:
            return t
    raise PourEnvError(f"unknown robot {robot!r}; valid: None (human), 'franka', 'kinova'")


def register_tasks():
    """Register the TASKS with gymnasium (entry point gym_pour.env:PourEnv)."""
    for t in TASKS:
        register(id=t.env_id, entry_point="gym_pour.env:PourEnv", max_episode_steps=t.max_episode_steps,
                 kwargs={"robot": t.robot})


# ---------------------------------------------------------------------------- reset options
# a sanity cap: how many fit depends on the bottle (original 189, tall 153); beyond that
# scene.grain_start_positions_bottle raises at reset
MAX_GRAINS = 200
# above any pour height: the cup rims are at most 11.5 cm high, the human demos lift 5-12 cm
MAX_START_LIFT_M = 0.3


def check_options(o: dict):
    """Raise PourEnvError naming the first invalid reset option of o."""
    scene.cup_spec(o["cup"])
    scene.bottle_spec(o["bottle"])
    scene.get_configuration(o["configuration"])
    scene.appearance_spec(o["appearance"])
    if not (isinstance(o["n_grains"], (int, np.integer)) and 1 <= o["n_grains"] <= MAX_GRAINS):
        raise PourEnvError(f"n_grains must be an int in 1..{MAX_GRAINS}, got {o['n_grains']!r}")
    if o["depth_noise_std"] < 0 or not 0 <= o["depth_dropout"] < 1:
        raise PourEnvError("depth_noise_std must be >= 0 and depth_dropout in [0, 1)")
    if not 0.0 <= o["start_lift_m"] <= MAX_START_LIFT_M:
        raise PourEnvError(f"start_lift_m must be in [0, {MAX_START_LIFT_M}] m, got {o['start_lift_m']!r}")


def merge_options(defaults: dict, options: dict | None) -> dict:
    """The env's defaults updated with reset(options=...), checked. Keys LeRobot's evaluator
    adds for its own bookkeeping ("lerobot_*") are ignored; other unknown keys raise."""
    opts = dict(defaults)
    if options:
        options = {k: v for k, v in options.items() if not str(k).startswith("lerobot_")}
        unknown = set(options) - set(opts)
        if unknown:
            raise PourEnvError(f"unknown reset option(s) {sorted(unknown)}; valid: {sorted(opts)}")
        opts.update(options)
    opts["n_grains"] = int(opts["n_grains"]) if isinstance(opts["n_grains"], (int, np.integer)) else opts["n_grains"]
    check_options(opts)
    return opts
