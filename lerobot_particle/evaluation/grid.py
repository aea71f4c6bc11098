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

import time
from dataclasses import dataclass, field
from pathlib import Path

from ..data.prepared import REQUEST_KEY
from .errors import EvaluationError
from .protocol import ARMS, EPISODE_STEPS, FULL_EPISODE_STEPS, PROTOCOLS, START_LIFT_M
from .report import table_5_3, write_report
from .runner import TIMING_FIELDS, RunSpec, TrialTask, run_trials
from .seeds import trial_seed
from .trial import SETTLED_STEPS_TO_END, apply_policy_overrides, env_kwargs_for_policy, read_policy_config


@dataclass
class GridEvalConfig:
    policy_path: str
    robot: str = "franka"  # franka | kinova | ur5e
    # "full": grasp the bottle from the table, pour, put it back (gym_pour's Pour*Full-v0); "lifted": the
    # bottle starts in the hand, start_lift_m up (the thesis' protocol, Pour*-v0)
    protocol: str = "full"
    configurations: list[str] | None = None  # default: all 24
    trials: int = 4
    seed: int = 0
    cup: str = "original"
    bottle: str = "original"
    n_grains: int = 60
    # the amount asked (gym_pour): the bottle's fill level (share of its capacity; None: n_grains grains)
    # and the share of its content to pour; cup_depth: the camera above the cup, whose depth frames the
    # closed loop watches the cup fill with (None: on when part of the content is asked)
    fill: float | None = None
    pour_amount: float = 1.0
    cup_depth: bool | None = None
    episode_length: int | None = None  # None: the protocol's (EPISODE_STEPS lifted, FULL_EPISODE_STEPS full)
    start_lift_m: float = START_LIFT_M  # the lifted protocol's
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
    # gym_pour's placement: "grid" (the default), "table" or "table_held_out" (both objects anywhere on the
    # table; the cup in its held-out corner: gym_pour/placement.py). A table placement runs the configuration
    # "table", ``trials`` times, each trial on its own drawn placement
    placement: str = "grid"
    # what stands in the way (gym_pour/obstacles.py): "box", "bottle" or "shelf" on every trial's table, and the
    # scene cloud the policy sees it by; None: nothing
    obstacle: str | None = None
    # end a trial once the policy's plan is executed and the grains stayed settled SETTLED_STEPS_TO_END
    # steps (run_trial); False: every trial runs episode_length steps
    stop_when_settled: bool = True
    # how a closed loop re-reads the clouds: "tracker" (the pixel tracker on the rendered RGB-D frames,
    # evaluation/tracked_observation.py) or "segmentation" (each frame's segmentation buffer);
    # None: the tracker when the policy replans (replan_hz > 0)
    perception: str | None = None


def amount_env_kwargs(cfg: GridEvalConfig, conditioned: bool = False) -> dict:
    """gym_pour's grains, fill level, amount and cup camera of a grid-eval config; ``conditioned``: the policy
    is conditioned on the request (``observation.pour_request``, which comes with the cup camera), so a
    stated fill level turns the camera on even for a request of all of it."""
    depth = (cfg.pour_amount < 1.0 or (conditioned and cfg.fill is not None)) if cfg.cup_depth is None else cfg.cup_depth
    return {**({"n_grains": cfg.n_grains} if cfg.fill is None else {"fill": cfg.fill}),
            **({} if cfg.pour_amount == 1.0 else {"pour_amount": cfg.pour_amount}), **({"cup_depth": True} if depth else {})}


def env_id(robot: str, protocol: str = "lifted") -> str:
    """The gym_pour env id of an arm of :data:`~.protocol.ARMS` and a protocol (``gym_pour/PourFrankaFull-v0``
    for the full task, ``gym_pour/PourFranka-v0`` for the lifted one, ...)."""
    if robot not in ARMS:
        raise EvaluationError(f"robot {robot!r}: expected one of {list(ARMS)}")
    if protocol not in PROTOCOLS:
        raise EvaluationError(f"protocol {protocol!r}: expected one of {list(PROTOCOLS)}")
    from gym_pour.tasks import task_for

    return task_for(robot, protocol).env_id


def check_protocol(config, protocol: str, overrides: dict) -> None:
    """What the full task cannot run yet, as an :class:`EvaluationError` that says what to pass:
    a policy trained on the lifted protocol's 7-value bottle poses (the visual and privileged
    baselines), and the particle policy's closed loop (its servo corrects a held bottle's motion)."""
    if protocol != "full":
        return
    if config.type != "particle":
        action = (config.output_features or {}).get("action")
        if action is None or tuple(action.shape) != (8,):
            shape = None if action is None else tuple(action.shape)
            raise EvaluationError(f"protocol 'full' needs a policy whose actions are the full task's (8,) TCP pose + "
                                  f"gripper; this {config.type} policy acts in {shape} (the lifted protocol's bottle "
                                  f"poses): evaluate it with --protocol lifted")
    elif float(overrides.get("replan_hz", getattr(config, "replan_hz", 0.0)) or 0.0) > 0:
        raise EvaluationError("the closed loop (replan_hz > 0) servos a bottle that starts in the hand: evaluate it "
                              "with --protocol lifted")


def episode_steps(protocol: str, episode_length: int | None) -> int:
    """A trial's control steps: ``episode_length``, or the protocol's default."""
    if episode_length is not None:
        return episode_length
    return FULL_EPISODE_STEPS if protocol == "full" else EPISODE_STEPS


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
    env_id(cfg.robot, cfg.protocol)
    check_run_options(trials=cfg.trials, workers=cfg.workers, ray_address=cfg.ray_address)
    _positive_int("episode length", cfg.episode_length, allow_none=True)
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
    if cfg.obstacle is not None:
        from gym_pour.obstacles import OBSTACLES

        if cfg.obstacle not in OBSTACLES:
            raise EvaluationError(f"obstacle (--obstacle) {cfg.obstacle!r}: expected one of {list(OBSTACLES)}")
    if cfg.placement != "grid":
        return table_configurations(cfg)
    return configuration_list(cfg.configurations)


def table_configurations(cfg: GridEvalConfig) -> list[str]:
    """The one configuration, "table", of a table placement's run (its trials draw their placements)."""
    from gym_pour.placement import PLACEMENTS, TABLE_CONFIGURATION

    if cfg.placement not in PLACEMENTS:
        raise EvaluationError(f"placement (--placement) {cfg.placement!r}: expected one of {list(PLACEMENTS)}")
    if cfg.configurations not in (None, [TABLE_CONFIGURATION]):
        raise EvaluationError(f"--placement {cfg.placement} draws both objects anywhere on the table: leave out "
                              f"--configurations {' '.join(cfg.configurations)} (its trials run as the one "
                              f"configuration {TABLE_CONFIGURATION!r}; --trials sets how many)")
    if cfg.position_jitter_m is not None:
        raise EvaluationError(f"--position-jitter jitters the grid points; --placement {cfg.placement} has none: "
                              "leave one of them out")
    return [TABLE_CONFIGURATION]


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


PERCEPTION = ("tracker", "segmentation")


def resolve_perception(perception: str | None, config) -> str:
    """How the trials re-read the clouds (:attr:`GridEvalConfig.perception`); None: the pixel
    tracker for a particle policy that replans, else the segmentation (nothing is re-read)."""
    if perception is None:
        replans = getattr(config, "type", None) == "particle" and getattr(config, "replan_hz", 0.0) > 0
        return "tracker" if replans else "segmentation"
    if perception not in PERCEPTION:
        raise EvaluationError(f"perception (--perception) {perception!r}: expected one of {list(PERCEPTION)}")
    return perception


def policy_source(policy_path, output_dir) -> dict:
    """Where a report's policy came from: a local checkpoint by its path relative to the report's
    folder and the SHA-256 of its files (``provenance.content_sha256``); a hub id as it is."""
    import os

    from ..provenance import CHECKPOINT_CONTENT, content_sha256

    local = Path(str(policy_path))
    if not local.is_dir():
        return {"policy_path": str(policy_path)}
    return {"policy_path": os.path.relpath(local.resolve(), Path(output_dir).resolve()),
            "policy_sha256": content_sha256(local, CHECKPOINT_CONTENT)}


def grid_eval(cfg: GridEvalConfig, output_dir, *, progress: bool = True) -> dict:
    """Run the grid; write ``report.json`` + ``heatmap.png`` into ``output_dir``; return the report."""
    from ..policy.checkpoint import check_checkpoint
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
    if is_particle:
        overrides.setdefault("protocol", cfg.protocol)
    full = cfg.protocol == "full"
    check_protocol(config, cfg.protocol, overrides)
    steps = episode_steps(cfg.protocol, cfg.episode_length)
    config = apply_policy_overrides(config, overrides)  # a bad override fails here, before any worker starts
    if is_particle and config.generator == "nearest_demonstration":  # so does a reference dataset that cannot serve
        from ..policy.reference import demonstration_bank

        demonstration_bank(config)
    env_kwargs = env_kwargs_for_policy(config)
    perception = resolve_perception(cfg.perception, config)
    if perception == "tracker":
        from .tracked_observation import TRACKER_IMAGE_HW

        env_kwargs["image_size"] = TRACKER_IMAGE_HW
    spec = RunSpec(policy_path=str(cfg.policy_path), overrides=overrides, device=cfg.device,
                   env_id=env_id(cfg.robot, cfg.protocol),
                   env_kwargs={"cup": cfg.cup, "bottle": cfg.bottle,
                               **amount_env_kwargs(cfg, is_particle and REQUEST_KEY in (config.input_features or {})),
                               "max_episode_steps": steps, **({} if full else {"start_lift_m": cfg.start_lift_m}),
                               "appearance": cfg.appearance, **env_kwargs, **check_perturbations(cfg.perturbations),
                               **({} if cfg.position_jitter_m is None else {"position_jitter_m": cfg.position_jitter_m}),
                               **({} if cfg.placement == "grid" else {"placement": cfg.placement}),
                               **({} if cfg.obstacle is None else {"obstacle": cfg.obstacle, "scene_cloud": True})},
                   torch_threads=cfg.torch_threads, stop_when_settled=cfg.stop_when_settled, perception=perception)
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
    meta = {**provenance(cfg.seed), "robot": cfg.robot, **policy_source(cfg.policy_path, output_dir), "trials_per_cell": cfg.trials,
            "cup": cfg.cup, "bottle": cfg.bottle, "n_grains": cfg.n_grains, "policy_overrides": overrides,
            "fill": cfg.fill, "pour_amount": cfg.pour_amount,
            "protocol": cfg.protocol, "env_id": env_id(cfg.robot, cfg.protocol),
            "start_lift_m": 0.0 if full else cfg.start_lift_m, "appearance": cfg.appearance,
            "perturbations": cfg.perturbations,
            **({} if cfg.position_jitter_m is None else {"position_jitter_m": cfg.position_jitter_m}),
            **({} if cfg.placement == "grid" else {"placement": cfg.placement}),
            **({} if cfg.obstacle is None else {"obstacle": cfg.obstacle}),
            "policy_type": config.type, "env_kwargs": {k: list(v) if isinstance(v, tuple) else v
                                                       for k, v in env_kwargs.items()},
            "seed_scheme": "trial_seed: sha256 of [seed, configuration, trial], 53 bits (evaluation/seeds.py)",
            "torch_threads": cfg.torch_threads, "execution": execution, "perception": perception,
            "episode_length": steps,
            "stop_when_settled": {"settled_steps": SETTLED_STEPS_TO_END} if cfg.stop_when_settled else False,
            "wall_s": time.perf_counter() - t0,
            "title": f"{config.type} on {cfg.robot}: success per configuration ({cfg.cup} cup, "
                     f"{cfg.bottle} bottle, {cfg.appearance} appearance)"}
    report = write_report(trials, output_dir, meta)
    report["table"] = table_5_3(trials)
    (Path(output_dir) / "table.txt").write_text(report["table"] + "\n")
    return report
