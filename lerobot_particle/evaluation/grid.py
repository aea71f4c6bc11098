"""``lerobot-particle grid-eval``: the thesis protocol (5.2) in ``gym_pour``.

Every configuration of the 24-cell grid x ``trials`` seeded trials, each a full episode:
observation -> LeRobot preprocessing (``preprocess_observation`` + the policy's own
pre/post-processors, exactly as ``lerobot-eval`` runs them) -> ``select_action`` -> env.
Trials the env reports as kinematically infeasible are not graded (thesis: asterisks).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .protocol import EPISODE_STEPS, START_LIFT_M
from .report import table_5_3, write_report


@dataclass
class GridEvalConfig:
    policy_path: str
    robot: str = "franka"  # franka | kinova
    configurations: list[str] | None = None  # default: all 24
    trials: int = 4
    seed: int = 0
    cup: str = "original"
    bottle: str = "original"
    n_grains: int = 60
    episode_length: int = EPISODE_STEPS
    start_lift_m: float = START_LIFT_M
    feasibility_filter: bool = True  # particle policy: plan with the arm's kinematics (feasibility_arm = robot)
    appearance: str = "default"  # gym_pour scene look (table, background, lighting variants)
    policy_overrides: dict = field(default_factory=dict)  # e.g. {"use_rotation_correction": False}
    device: str = "cpu"


ENV_IDS = {"franka": "gym_pour/PourFranka-v0", "kinova": "gym_pour/PourKinova-v0"}


def read_policy_config(path):
    """A checkpoint's policy config, of whichever registered type (LeRobot's or ``particle``)."""
    import lerobot.policies.factory  # noqa: F401  (registers LeRobot's policy configs)
    from lerobot.configs.policies import PreTrainedConfig

    from .. import policy  # noqa: F401  (registers "particle")

    return PreTrainedConfig.from_pretrained(path)


def load_policy(path: str, overrides: dict, device: str = "cpu"):
    """The checkpoint's policy (the particle policy or any LeRobot policy, e.g. ``diffusion``)
    and its LeRobot pre/post-processors."""
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors

    from ..policy import ParticleDiffusionConfig, ParticleDiffusionPolicy

    config = read_policy_config(path)
    for key, value in overrides.items():
        if not hasattr(config, key):
            raise ValueError(f"policy override {key!r}: {type(config).__name__} has no such field")
        setattr(config, key, value)
    config.device = device
    cls = ParticleDiffusionPolicy if isinstance(config, ParticleDiffusionConfig) else get_policy_class(config.type)
    policy = cls.from_pretrained(path, config=config)
    policy.eval()
    pre, post = make_pre_post_processors(policy.config, pretrained_path=path,
                                         preprocessor_overrides={"device_processor": {"device": device}})
    return policy, pre, post


def env_kwargs_for_policy(config) -> dict:
    """The env observation/action interface a policy was trained on.

    The particle policy plans once from the first observation (``obs_every=0``) and acts in
    the held object's displacement (``action_frame="relative"``). A visual policy trained on
    ``record-robot-demos`` data sees ``observation.images.<camera>`` at its trained size every
    step and acts in world poses.
    """
    if getattr(config, "type", None) == "particle":
        return {"action_frame": "relative", "obs_every": 0}
    cameras, size = [], None
    for key, feature in config.input_features.items():
        if key.startswith("observation.images."):
            cameras.append(key.removeprefix("observation.images."))
            size = tuple(feature.shape[-2:])  # (C, H, W)
    if not cameras:
        raise ValueError(f"policy type {config.type!r} has no observation.images.* inputs and is not the particle "
                         f"policy: grid-eval cannot tell which observations it needs")
    return {"action_frame": "world", "obs_every": 1, "pixels_cameras": tuple(cameras), "image_size": size}


def _batched(obs: dict) -> dict:
    """A single env observation as a batch of one (nested dicts, e.g. several cameras, too)."""
    return {k: _batched(v) if isinstance(v, dict) else np.asarray(v)[None] for k, v in obs.items()}


def run_trial(env, policy, preprocessor, postprocessor, seed: int) -> dict:
    """One seeded episode; returns the trial record (outcome, grains, feasibility, timing)."""
    import torch
    from lerobot.envs.utils import preprocess_observation

    obs, info = env.reset(seed=seed)
    policy.reset()
    torch.manual_seed(seed)  # the diffusion samples: a trial replays exactly from its seed
    t0 = time.perf_counter()
    plan_s = None
    steps = 0
    while True:
        batch = preprocess_observation(_batched(obs))
        batch["task"] = [env.unwrapped.task_description]
        batch = preprocessor(batch)
        t_plan = time.perf_counter()
        with torch.inference_mode():
            action = policy.select_action(batch)
        if plan_s is None:
            plan_s = time.perf_counter() - t_plan
            plans = getattr(policy, "last_plans", None)  # the particle policy's PlanResult list
            feasibility = plans[0].feasibility if plans else None
        action = postprocessor(action)
        obs, _, terminated, truncated, info = env.step(action[0].cpu().numpy().astype(np.float32))
        steps += 1
        if info.get("infeasible") or terminated or truncated:
            break
    outcome = info.get("outcome", "none")
    if info.get("infeasible"):
        outcome = "infeasible"
    elif info.get("sim_fault"):
        outcome = "sim_fault"
    return {
        "seed": seed,
        "outcome": outcome,
        "is_success": bool(info.get("is_success", False)) and outcome in ("perfect", "near"),
        "grains": info.get("grains"),
        "infeasible_reason": info.get("infeasible") or "",
        "steps": steps,
        "plan_s": plan_s,
        # the planner's own verdict (feasibility filter on): could the arm follow the plan, and
        # how many candidates it tried
        "planner_feasible": None if feasibility is None else feasibility.feasible,
        "candidates_tried": None if feasibility is None else feasibility.tried,
        "spin_deg": None if feasibility is None else feasibility.spin_deg,
        "episode_s": time.perf_counter() - t0,
    }


def grid_eval(cfg: GridEvalConfig, output_dir, *, progress: bool = True) -> dict:
    """Run the grid; write ``report.json`` + ``heatmap.png`` into ``output_dir``; return the report."""
    import gymnasium as gym

    import gym_pour

    from ..provenance import provenance

    if cfg.robot not in ENV_IDS:
        raise ValueError(f"robot {cfg.robot!r}: expected one of {sorted(ENV_IDS)}")
    names = cfg.configurations or gym_pour.configuration_names()
    for name in names:
        gym_pour.get_configuration(name)  # unknown names fail here, listing the valid ones
    overrides = dict(cfg.policy_overrides)
    is_particle = read_policy_config(cfg.policy_path).type == "particle"
    if cfg.feasibility_filter and is_particle:
        overrides.setdefault("feasibility_arm", cfg.robot)
    policy, pre, post = load_policy(cfg.policy_path, overrides, cfg.device)
    env_kwargs = env_kwargs_for_policy(policy.config)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(names) * cfg.trials, desc=f"grid-eval {cfg.robot}", unit="trial")
    trials = []
    t0 = time.perf_counter()
    for c_index, name in enumerate(names):
        env = gym.make(ENV_IDS[cfg.robot], configuration=name, cup=cfg.cup, bottle=cfg.bottle, n_grains=cfg.n_grains,
                       max_episode_steps=cfg.episode_length, start_lift_m=cfg.start_lift_m,
                       appearance=cfg.appearance, **env_kwargs)
        try:
            for k in range(cfg.trials):
                seed = cfg.seed * 1_000_003 + c_index * 101 + k
                trial = run_trial(env, policy, pre, post, seed)
                trial["configuration"] = name
                trials.append(trial)
                if bar:
                    bar.update(1)
        finally:
            env.close()
    if bar:
        bar.close()
    meta = {**provenance(cfg.seed), "robot": cfg.robot, "policy_path": str(cfg.policy_path), "trials_per_cell": cfg.trials,
            "cup": cfg.cup, "bottle": cfg.bottle, "n_grains": cfg.n_grains, "policy_overrides": overrides,
            "start_lift_m": cfg.start_lift_m, "appearance": cfg.appearance,
            "policy_type": policy.config.type, "env_kwargs": {k: list(v) if isinstance(v, tuple) else v
                                                              for k, v in env_kwargs.items()},
            "wall_s": time.perf_counter() - t0,
            "title": f"{policy.config.type} on {cfg.robot}: success per configuration ({cfg.cup} cup, "
                     f"{cfg.bottle} bottle, {cfg.appearance} appearance)"}
    report = write_report(trials, output_dir, meta)
    report["table"] = table_5_3(trials)
    (Path(output_dir) / "table.txt").write_text(report["table"] + "\n")
    return report
