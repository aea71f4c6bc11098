"""gym_pour: MuJoCo pouring environments (Franka Panda, Kinova Gen3, scripted human).

    import gymnasium as gym, gym_pour
    env = gym.make("gym_pour/PourFranka-v0")          # or PourKinova-v0, PourHuman-v0
    obs, info = env.reset(seed=0, options={"configuration": "A1->C1", "cup": "white"})

See docs/gym_pour.md for the action / observation / info specification.
Imports only gymnasium, mujoco, numpy and scipy.
"""

import os

# headless default (no X display): MuJoCo's EGL backend; set MUJOCO_GL yourself to override
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

from gymnasium.envs.registration import register  # noqa: E402

from . import grading, transforms  # noqa: E402,F401
from .errors import PourEnvError
from .scene import (BOTTLE_VARIANTS, CUP_VARIANTS, GRID_POSITIONS_M, configuration_names,
                    get_configuration)

__all__ = ["PourEnvError", "configuration_names", "get_configuration", "CUP_VARIANTS",
           "BOTTLE_VARIANTS", "GRID_POSITIONS_M", "ENV_IDS"]

ENV_IDS = ("gym_pour/PourFranka-v0", "gym_pour/PourKinova-v0", "gym_pour/PourHuman-v0")

register(id="gym_pour/PourFranka-v0", entry_point="gym_pour.env:PourEnv", max_episode_steps=150,
         kwargs={"robot": "franka"})
register(id="gym_pour/PourKinova-v0", entry_point="gym_pour.env:PourEnv", max_episode_steps=150,
         kwargs={"robot": "kinova"})
register(id="gym_pour/PourHuman-v0", entry_point="gym_pour.env:PourEnv", max_episode_steps=120,
         kwargs={"robot": None})
