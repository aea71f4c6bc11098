"""``lerobot-particle grid-eval``: the thesis protocol (5.2) in ``gym_pour``.

Every configuration of the 24-cell grid x ``trials`` seeded trials, each a full episode:
observation -> LeRobot preprocessing (``preprocess_observation`` + the policy's own
pre/post-processors, exactly as ``lerobot-eval`` runs them) -> ``select_action`` -> env.
Trials the env reports as kinematically infeasible are not graded (thesis: asterisks).

Trial k of configuration c has the seed ``seeds.trial_seed(seed, c, k)``, whatever else the
run evaluates. ``workers`` local processes or a Ray cluster (``ray_address``) run the same
trials with the same results (``runner.py``).
"""

from __future__ import annotations

import dataclasses
import difflib
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import EvaluationError
from .protocol import EPISODE_STEPS, START_LIFT_M
from .report import table_5_3, write_report
from .runner import TIMING_FIELDS, RunSpec, TrialTask, run_trials
from .seeds import trial_seed


@dataclass
class GridEvalConfig:
    policy_path: str
    robot: str = "franka"  # franka | kinova | ur5e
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
    workers: int | None = None  # local worker processes (None, 1: this process); Ray actors with ray_address
    ray_address: str | None = None  # "local" (start a local Ray instance), "auto", "ray://host:10001", ...
    torch_threads: int = 1  # torch threads per trial: a trial's numbers must not depend on the thread count
    # gym_pour perturbations of every trial: {"cup_shift": {...}, "grasp_slip": {...}, "first_frame_noise": 5.0}
    perturbations: dict = field(default_factory=dict)
    # None: gym_pour's default (3 mm around the grid points); up to 0.10 m: off the grid, anywhere between them
    position_jitter_m: float | None = None
    # end a trial once the policy's plan is executed and the grains stayed settled SETTLED_STEPS_TO_END
    # steps (run_trial); False: every trial runs episode_length steps
    stop_when_settled: bool = True


ENV_IDS = {"franka": "gym_pour/PourFranka-v0", "kinova": "gym_pour/PourKinova-v0", "ur5e": "gym_pour/PourUR5e-v0"}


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
        "steps": steps,
        "settled_end_step": settled_end_step,
        **({"when_settled": when_settled} if when_settled is not None else {}),
        "plan_s": plan_s,
        # the planner's own verdict (feasibility filter on): could the arm follow the plan, and
        # how many candidates it tried
        "planner_feasible": None if feasibility is None else feasibility.feasible,
        "candidates_tried": None if feasibility is None else feasibility.tried,
        "spin_deg": None if feasibility is None else feasibility.spin_deg,
        # closed loop: control steps the plan waited for its corrections (per scene; one here)
        **({"servo_waited_steps": servos[0].waited} if servos else {}),
        "episode_s": time.perf_counter() - t0,
        **({"placement": placement} if placement is not None else {}),
        # the opening's offset from the cup at the deepest tilt (gym_pour.pour_geometry): executed, planned
        **({"pour_geometry": info["pour_geometry"]} if "pour_geometry" in info else {}),
        **({"plan_pour_geometry": plan_geometry} if plan_geometry is not None else {}),
        # when each perturbation fired (None: it never did, e.g. the bottle never tilted)
        **({"perturbations": {name: None if p is None else {k: p[k] for k in ("step", "trigger") if k in p}
                              for name, p in info["perturbations"].items()}} if "perturbations" in info else {}),
    }


def _positive_int(what: str, value, *, allow_none: bool = False) -> None:
    if value is None and allow_none:
        return
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise EvaluationError(f"{what} must be a positive integer, got {value!r}")


def check_run_options(*, trials=1, workers=None, ray_address=None) -> None:
    """The options ``grid-eval``, ``experiments`` and ``baseline-eval`` share, checked before
    anything is loaded."""
    _positive_int("trials (per configuration)", trials)
    _positive_int("workers", workers, allow_none=True)
    if ray_address is not None and (not isinstance(ray_address, str) or not ray_address.strip()):
        raise EvaluationError(f"ray address must be 'local', 'auto' or host:port, got {ray_address!r}")


def configuration_list(names: list[str] | None) -> list[str]:
    """Canonical configuration names ('a1-c1' -> 'A1->C1'); None: all 24. An empty list, an
    unknown or a repeated name is an :class:`EvaluationError`."""
    import gym_pour
    from gym_pour.errors import PourEnvError

    if names is None:
        return gym_pour.configuration_names()
    if not names:
        raise EvaluationError("no configurations given (leave --configurations out for all 24)")
    canonical = []
    for name in names:
        try:
            canonical.append(gym_pour.get_configuration(name).name)
        except PourEnvError:
            raise EvaluationError(f"unknown configuration {name!r}; valid: {' '.join(gym_pour.configuration_names())}") from None
    repeated = sorted({n for n in canonical if canonical.count(n) > 1})
    if repeated:
        raise EvaluationError(f"configuration(s) given more than once: {' '.join(repeated)} (their trials would repeat; "
                              f"raise --trials instead)")
    return canonical


def trial_tasks(seed: int, names: list[str], trials: int) -> list[TrialTask]:
    """The run's trials in the serial order: configuration by configuration, trial by trial."""
    return [TrialTask(index=i * trials + k, configuration=name, trial=k, seed=trial_seed(seed, name, k))
            for i, name in enumerate(names) for k in range(trials)]


def check_perturbations(perturbations: dict, depth_noise_std: float = 0.002) -> dict:
    """gym_pour perturbation options, checked by the env's own checks before any trial runs
    (an :class:`EvaluationError` naming the option, the valid values and the fix)."""
    from gym_pour import perturbations as gp
    from gym_pour.errors import PourEnvError

    if not isinstance(perturbations, dict):
        raise EvaluationError(f"perturbations must be a dict of name -> option, got {perturbations!r}")
    unknown = sorted(set(perturbations) - set(gp.NAMES), key=str)
    if unknown:
        raise EvaluationError(f"unknown perturbation(s) {unknown}; valid: {list(gp.NAMES)}")
    try:
        gp.check({**dict.fromkeys(gp.NAMES), "depth_noise_std": depth_noise_std, **perturbations})
    except PourEnvError as exc:
        raise EvaluationError(str(exc)) from None
    return {k: v for k, v in perturbations.items() if v is not None}


def check_grid_config(cfg: GridEvalConfig) -> list[str]:
    """Every option checked before the policy is loaded; returns the canonical configurations."""
    if cfg.robot not in ENV_IDS:
        raise EvaluationError(f"robot {cfg.robot!r}: expected one of {sorted(ENV_IDS)}")
    check_run_options(trials=cfg.trials, workers=cfg.workers, ray_address=cfg.ray_address)
    _positive_int("episode length", cfg.episode_length)
    _positive_int("torch threads", cfg.torch_threads)
    if isinstance(cfg.seed, bool) or not isinstance(cfg.seed, int):
        raise EvaluationError(f"seed must be an integer, got {cfg.seed!r}")
    if not isinstance(cfg.policy_overrides, dict):
        raise EvaluationError(f"policy overrides must be a dict of field -> value, got {cfg.policy_overrides!r}")
    check_perturbations(cfg.perturbations)
    if cfg.position_jitter_m is not None:
        from gym_pour import tasks
        from gym_pour.errors import PourEnvError

        try:
            tasks.check_options({"position_jitter_m": cfg.position_jitter_m})
        except PourEnvError as exc:
            raise EvaluationError(str(exc)) from None
    return configuration_list(cfg.configurations)


def _nan_free(x):
    """``x`` with NaN as the string "NaN" and tuples as lists, so that equal reports compare equal."""
    if isinstance(x, dict):
        return {k: _nan_free(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_nan_free(v) for v in x]
    return "NaN" if isinstance(x, float) and x != x else x


def comparable(report: dict) -> dict:
    """The report without what measures time or how it ran (``wall_s``, ``utc``, ``execution``,
    the trials' ``plan_s`` / ``episode_s``, the rendered table): equal for any number of workers."""
    meta = {k: v for k, v in report["meta"].items() if k not in ("wall_s", "utc", "execution")}
    trials = [{k: v for k, v in t.items() if k not in TIMING_FIELDS} for t in report["trials"]]
    rest = {k: v for k, v in report.items() if k not in ("meta", "trials", "table")}
    return _nan_free({**rest, "meta": meta, "trials": trials})


def grid_eval(cfg: GridEvalConfig, output_dir, *, progress: bool = True) -> dict:
    """Run the grid; write ``report.json`` + ``heatmap.png`` into ``output_dir``; return the report."""
    from ..errors import check_checkpoint
    from ..provenance import provenance

    names = check_grid_config(cfg)
    out = Path(output_dir)
    if out.exists() and not out.is_dir():
        raise EvaluationError(f"--output {output_dir}: exists and is not a folder; name a folder for report.json")
    check_checkpoint(cfg.policy_path, processors=True)  # a missing or broken checkpoint fails before any trial
    overrides = dict(cfg.policy_overrides)
    config = read_policy_config(cfg.policy_path)
    is_particle = config.type == "particle"
    if cfg.feasibility_filter and is_particle:
        overrides.setdefault("feasibility_arm", cfg.robot)
    config = apply_policy_overrides(config, overrides)  # a bad override fails here, before any worker starts
    env_kwargs = env_kwargs_for_policy(config)
    spec = RunSpec(policy_path=str(cfg.policy_path), overrides=overrides, device=cfg.device, env_id=ENV_IDS[cfg.robot],
                   env_kwargs={"cup": cfg.cup, "bottle": cfg.bottle, "n_grains": cfg.n_grains,
                               "max_episode_steps": cfg.episode_length, "start_lift_m": cfg.start_lift_m,
                               "appearance": cfg.appearance, **env_kwargs, **check_perturbations(cfg.perturbations),
                               **({} if cfg.position_jitter_m is None else {"position_jitter_m": cfg.position_jitter_m})},
                   torch_threads=cfg.torch_threads, stop_when_settled=cfg.stop_when_settled)
    tasks = trial_tasks(cfg.seed, names, cfg.trials)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), desc=f"grid-eval {cfg.robot}", unit="trial")
    t0 = time.perf_counter()
    try:
        trials, execution = run_trials(spec, tasks, workers=cfg.workers, ray_address=cfg.ray_address,
                                       on_result=(lambda record: bar.update(1)) if bar else None)
    finally:
        if bar:
            bar.close()
    meta = {**provenance(cfg.seed), "robot": cfg.robot, "policy_path": str(cfg.policy_path), "trials_per_cell": cfg.trials,
            "cup": cfg.cup, "bottle": cfg.bottle, "n_grains": cfg.n_grains, "policy_overrides": overrides,
            "start_lift_m": cfg.start_lift_m, "appearance": cfg.appearance, "perturbations": cfg.perturbations,
            **({} if cfg.position_jitter_m is None else {"position_jitter_m": cfg.position_jitter_m}),
            "policy_type": config.type, "env_kwargs": {k: list(v) if isinstance(v, tuple) else v
                                                       for k, v in env_kwargs.items()},
            "seed_scheme": "trial_seed: sha256 of [seed, configuration, trial], 53 bits (evaluation/seeds.py)",
            "torch_threads": cfg.torch_threads, "execution": execution,
            "episode_length": cfg.episode_length,
            "stop_when_settled": {"settled_steps": SETTLED_STEPS_TO_END} if cfg.stop_when_settled else False,
            "wall_s": time.perf_counter() - t0,
            "title": f"{config.type} on {cfg.robot}: success per configuration ({cfg.cup} cup, "
                     f"{cfg.bottle} bottle, {cfg.appearance} appearance)"}
    report = write_report(trials, output_dir, meta)
    report["table"] = table_5_3(trials)
    (Path(output_dir) / "table.txt").write_text(report["table"] + "\n")
    return report
