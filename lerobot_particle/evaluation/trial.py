"""One grid trial: a policy loaded from its checkpoint, run for one seeded episode.

observation -> LeRobot preprocessing (``preprocess_observation`` + the policy's own
pre/post-processors, exactly as ``lerobot-eval`` runs them) -> ``select_action`` -> env.
"""

from __future__ import annotations

import dataclasses
import difflib
import time

import numpy as np

from .errors import EvaluationError


def read_policy_config(path):
    """A checkpoint's policy config, of whichever registered type (LeRobot's or ``particle``)."""
    import lerobot.policies.factory  # noqa: F401  (registers LeRobot's policy configs)
    from lerobot.configs.policies import PreTrainedConfig

    from .. import policy  # noqa: F401  (registers "particle")

    return PreTrainedConfig.from_pretrained(path)


def _override_value(config, key: str, value):
    """``value`` checked against the type of the config's current value (None: anything)."""
    current = getattr(config, key)
    name = type(config).__name__
    if current is None or value is None:
        return value
    ok = True
    if isinstance(current, bool):
        ok = isinstance(value, bool)
    elif isinstance(current, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(current, float):
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        value = float(value) if ok else value
    elif isinstance(current, str):
        ok = isinstance(value, str)
    elif isinstance(current, list | tuple):
        ok = isinstance(value, list | tuple)
        value = type(current)(value) if ok else value
    if not ok:
        raise EvaluationError(f"policy override {key}={value!r}: {name}.{key} is of type {type(current).__name__} "
                              f"(the checkpoint has {current!r})")
    return value


def apply_policy_overrides(config, overrides: dict):
    """Set ``overrides`` on a policy config; an unknown field or a value of the wrong type is an
    :class:`EvaluationError` naming the field (and the closest field names)."""
    fields = {f.name for f in dataclasses.fields(config)}
    for key, value in overrides.items():
        if key not in fields:
            close = difflib.get_close_matches(str(key), sorted(fields), n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else f"; its fields: {', '.join(sorted(fields))}"
            raise EvaluationError(f"policy override {key!r}: {type(config).__name__} has no field {key!r}{hint}")
        setattr(config, key, _override_value(config, key, value))
    check_values = getattr(config, "check_values", None)  # the particle config's own value checks
    if overrides and callable(check_values):
        try:
            check_values()
        except ValueError as exc:
            raise EvaluationError(f"policy overrides {overrides}: {exc}") from None
    return config


def load_policy(path: str, overrides: dict, device: str = "cpu"):
    """The checkpoint's policy (the particle policy or any LeRobot policy, e.g. ``diffusion``)
    and its LeRobot pre/post-processors."""
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors

    from ..policy import ParticleDiffusionConfig, ParticleDiffusionPolicy

    config = apply_policy_overrides(read_policy_config(path), overrides)
    config.device = device
    cls = ParticleDiffusionPolicy if isinstance(config, ParticleDiffusionConfig) else get_policy_class(config.type)
    policy = cls.from_pretrained(path, config=config)
    policy.eval()
    pre, post = make_pre_post_processors(policy.config, pretrained_path=path,
                                         preprocessor_overrides={"device_processor": {"device": device}})
    return policy, pre, post


def env_kwargs_for_policy(config) -> dict:
    """The env observation/action interface a policy was trained on.

    The particle policy plans once from the first observation and acts in the held object's
    displacement (``action_frame="relative"``); open loop it needs no later observation
    (``obs_every=0``), closed loop one every ``control_hz / replan_hz`` steps. A visual policy trained on
    ``record-robot-demos`` data sees ``observation.images.<camera>`` at its trained size every
    step and acts in world poses; a privileged policy (``record-robot-demos --observation state``:
    ``observation.environment_state`` and no images) sees the objects' true poses every step
    (the env's ``privileged_state``) and acts in world poses.
    """
    from lerobot.utils.constants import OBS_ENV_STATE

    if getattr(config, "type", None) == "particle":
        if getattr(config, "protocol", "lifted") == "full":  # TCP + gripper actions, a fresh frame after the grasp
            from ..policy.full_task import FULL_TASK_OBSERVATION_PERIOD

            return {"action_frame": "world", "obs_every": FULL_TASK_OBSERVATION_PERIOD}
        replan_hz = getattr(config, "replan_hz", 0.0)
        return {"action_frame": "relative",
                "obs_every": max(1, round(config.control_hz / replan_hz)) if replan_hz > 0 else 0}
    cameras, size = [], None
    for key, feature in config.input_features.items():
        if key.startswith("observation.images."):
            cameras.append(key.removeprefix("observation.images."))
            size = tuple(feature.shape[-2:])  # (C, H, W)
    privileged = OBS_ENV_STATE in config.input_features
    if not cameras and not privileged:
        raise EvaluationError(f"policy type {config.type!r} has neither observation.images.* nor "
                              f"{OBS_ENV_STATE} inputs and is not the particle policy: grid-eval cannot tell which "
                              f"observations it needs (its inputs: {sorted(config.input_features)})")
    kwargs = {"action_frame": "world", "obs_every": 1}
    if cameras:
        kwargs.update(pixels_cameras=tuple(cameras), image_size=size)
    if privileged:
        kwargs["privileged_state"] = True
    return kwargs


def _batched(obs: dict) -> dict:
    """A single env observation as a batch of one (nested dicts, e.g. several cameras, too)."""
    return {k: _batched(v) if isinstance(v, dict) else np.asarray(v)[None] for k, v in obs.items()}


#: control steps (1 s at 10 Hz) that the grains must stay settled, after the policy's plan is executed,
#: for a trial to end before ``episode_length`` (run_trial's ``stop_when_settled``)
SETTLED_STEPS_TO_END = 10


def _plan_executed(policy) -> bool:
    """Whether the policy has commanded the last frame of its plan (a policy that does not say,
    e.g. a visual diffusion policy, never has: its trials run the whole episode)."""
    return bool(getattr(policy, "plan_executed", False))


def run_trial(env, policy, preprocessor, postprocessor, seed: int, stop_when_settled: bool = True) -> dict:
    """One seeded episode; returns the trial record (outcome, grains, feasibility, timing).

    The episode ends when the env ends it (the step limit, a simulation fault), when the arm cannot
    follow (``infeasible``), or, with ``stop_when_settled``, :data:`SETTLED_STEPS_TO_END` steps
    after the policy's plan was executed with every grain settled (none moving faster than
    gym_pour's 5 cm/s) on each of them: the arm holds the last pose, so nothing is left to happen
    (the thesis, too, counts the grains once the motion is executed). ``settled_end_step`` is the
    step that rule fires at (None: it never did); without ``stop_when_settled`` the episode runs
    on and ``when_settled`` records the outcome there, to check against the final one.
    """
    import torch
    from lerobot.envs.utils import preprocess_observation

    obs, info = env.reset(seed=seed)
    T_world_bottle_first = info["T_world_bottle"]
    placement = info.get("placement")  # where the objects stood (xy, m)
    policy.reset()
    torch.manual_seed(seed)  # the diffusion samples: a trial replays exactly from its seed
    t0 = time.perf_counter()
    plan_s = 0.0  # the longest select_action call: the one that plans
    steps = 0
    settled_run, settled_end_step, when_settled = 0, None, None
    while True:
        batch = preprocess_observation(_batched(obs))
        batch["task"] = [env.unwrapped.task_description]
        batch = preprocessor(batch)
        t_plan = time.perf_counter()
        with torch.inference_mode():
            action = policy.select_action(batch)
        plan_s = max(plan_s, time.perf_counter() - t_plan)
        action = postprocessor(action)
        obs, _, terminated, truncated, info = env.step(action[0].cpu().numpy().astype(np.float32))
        steps += 1
        if info.get("infeasible") or terminated or truncated:
            break
        settled_run = settled_run + 1 if info.get("settled") and _plan_executed(policy) else 0
        if settled_run == SETTLED_STEPS_TO_END and settled_end_step is None:
            settled_end_step = steps
            if stop_when_settled:
                break
            when_settled = {"outcome": info.get("outcome", "none"), "is_success": bool(info.get("is_success", False)),
                            "grains": info.get("grains")}
    plans = getattr(policy, "last_plans", None)  # the particle policy's PlanResult list
    feasibility = plans[0].feasibility if plans else None
    servos = getattr(policy, "servos", None)  # the particle policy's closed loop
    outcome = info.get("outcome", "none")
    plan_geometry = None
    if plans and hasattr(env.unwrapped, "pour_offset_of"):  # the bottle where the plan means it to go
        P = plans[0].poses_world
        plan_geometry = env.unwrapped.pour_offset_of(P @ np.linalg.inv(P[0]) @ T_world_bottle_first)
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
        "sim_fault": info.get("sim_fault") or "",  # the env's fault detector's finding (gym_pour.grading.FaultMonitor)
        "steps": steps,
        "settled_end_step": settled_end_step,
        **({"when_settled": when_settled} if when_settled is not None else {}),
        "plan_s": plan_s,
        # the planner's own verdict (feasibility filter on): could the arm follow the plan, and
        # how many candidates it tried
        "planner_feasible": None if feasibility is None else feasibility.feasible,
        "candidates_tried": None if feasibility is None else feasibility.tried,
        "spin_deg": None if feasibility is None else feasibility.spin_deg,
        "lift_m": None if feasibility is None else feasibility.lift_m,  # the path raised over the cup (feasibility_lifts_m)
        # closed loop: control steps the plan waited for its corrections (per scene; one here), held its tilt
        # for the stream and the frame it ended the pour at (the amount asked: policy/amount.py)
        **({"servo_waited_steps": servos[0].waited, "servo_held_steps": servos[0].held,
            "pour_ended_at": servos[0].pour_ended_at} if servos else {}),
        # the amount asked, graded (gym_pour's info["amount"]) and the bottle's fill level
        **({"amount": info["amount"], "fill": info.get("fill")} if "amount" in info else {}),
        "episode_s": time.perf_counter() - t0,
        **({"placement": placement} if placement is not None else {}),
        # what stood in the way (gym_pour's info["obstacle"]: the time the bottle, the arm or the hand touched
        # it) and the closest the plan meant to carry the bottle to its cloud (m)
        **({"obstacle": {**info["obstacle"], "plan_clearance_m": plans[0].obstacle_clearance_m if plans else None}}
           if "obstacle" in info else {}),
        # the opening's offset from the cup at the deepest tilt (gym_pour.pour_geometry): executed, planned
        **({"pour_geometry": info["pour_geometry"]} if "pour_geometry" in info else {}),
        **({"plan_pour_geometry": plan_geometry} if plan_geometry is not None else {}),
        # the full task: the grasp the policy chose, the hold (gym_pour's GraspMonitor), the bottle put back,
        # the whole task's success
        **({"grasp": full.grasps[0].as_dict()} if (full := getattr(policy, "full_task", None)) and full.grasps else {}),
        **({"place_source": full.place_sources[0]} if full and full.place_sources else {}),
        **({"pour_view": full.pour_views[0]} if full and full.pour_views else {}),
        **({"plan_draws": full.plan_draws[0]} if full and getattr(full, "plan_draws", None) else {}),
        **({"pick_source": full.pick_sources[0]} if full and getattr(full, "pick_sources", None) else {}),
        **({k: info[k] for k in ("hold", "placed_upright", "task_success", "bottle_tilt_deg") if k in info}),
        # when each perturbation fired (None: it never did, e.g. the bottle never tilted)
        **({"perturbations": {name: None if p is None else {k: p[k] for k in ("step", "trigger") if k in p}
                              for name, p in info["perturbations"].items()}} if "perturbations" in info else {}),
    }
