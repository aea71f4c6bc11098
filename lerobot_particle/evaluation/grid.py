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
    episode_length: int = 200  # 20 s: a retimed plan (~110 steps) and time for the grains to settle
    start_lift_m: float = 0.09  # the bottle starts grasped, lifted where the demonstrations' pour starts
    feasibility_filter: bool = True  # plan with the arm's kinematics (policy.feasibility_arm = robot)
    policy_overrides: dict = field(default_factory=dict)  # e.g. {"use_rotation_correction": False}
    device: str = "cpu"


ENV_IDS = {"franka": "gym_pour/PourFranka-v0", "kinova": "gym_pour/PourKinova-v0"}


def load_policy(path: str, overrides: dict, device: str = "cpu"):
    """The checkpoint's policy and its LeRobot pre/post-processors."""
    from lerobot.policies.factory import make_pre_post_processors

    from ..policy import ParticleDiffusionConfig, ParticleDiffusionPolicy

    config = ParticleDiffusionConfig.from_pretrained(path)
    for key, value in overrides.items():
        if not hasattr(config, key):
            raise ValueError(f"policy override {key!r}: ParticleDiffusionConfig has no such field")
        setattr(config, key, value)
    config.device = device
    policy = ParticleDiffusionPolicy.from_pretrained(path, config=config)
    policy.eval()
    pre, post = make_pre_post_processors(policy.config, pretrained_path=path,
                                         preprocessor_overrides={"device_processor": {"device": device}})
    return policy, pre, post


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
        batch = preprocess_observation({k: np.asarray(v)[None] for k, v in obs.items()})
        batch["task"] = [env.unwrapped.task_description]
        batch = preprocessor(batch)
        t_plan = time.perf_counter()
        with torch.inference_mode():
            action = policy.select_action(batch)
        if plan_s is None:
            plan_s = time.perf_counter() - t_plan
            feasibility = (getattr(policy, "last_plans", None) or [{}])[0].get("feasibility")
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
        "planner_feasible": None if feasibility is None else feasibility["feasible"],
        "candidates_tried": None if feasibility is None else feasibility["tried"],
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
    if cfg.feasibility_filter:
        overrides.setdefault("feasibility_arm", cfg.robot)
    policy, pre, post = load_policy(cfg.policy_path, overrides, cfg.device)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(names) * cfg.trials, desc=f"grid-eval {cfg.robot}", unit="trial")
    trials = []
    t0 = time.perf_counter()
    for c_index, name in enumerate(names):
        env = gym.make(ENV_IDS[cfg.robot], configuration=name, cup=cfg.cup, bottle=cfg.bottle, n_grains=cfg.n_grains,
                       action_frame="relative", obs_every=0, max_episode_steps=cfg.episode_length,
                       start_lift_m=cfg.start_lift_m)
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
            "start_lift_m": cfg.start_lift_m,
            "wall_s": time.perf_counter() - t0,
            "title": f"{cfg.robot}: success per configuration ({cfg.cup} cup, {cfg.bottle} bottle)"}
    report = write_report(trials, output_dir, meta)
    report["table"] = table_5_3(trials)
    (Path(output_dir) / "table.txt").write_text(report["table"] + "\n")
    return report
