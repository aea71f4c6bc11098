"""The experiments beyond the main job, each a set of ``grid-eval`` runs of ``registry`` splits
with the main job's checkpoint (``<runs>/train``):

- ``lerobot-particle experiments``: the thesis' ablations (Table 5.4), random point order (5.3.1),
  unseen cups and bottle (Table 5.6), the Kinova on all 24, seed 7, off the grid;
- ``lerobot-particle closed-loop-eval``: open loop (the thesis) against closed loop (its 6.3);
- ``lerobot-particle amount-eval``: the fill level x the amount asked, open and closed loop (beyond the thesis, its 6.2);
- ``lerobot-particle baseline-eval``: the visual baseline beside the particle policy (5.4-5.5).

Each writes ``report.json`` files under ``<runs>``; then ``lerobot-particle results``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from .commands import MAIN_JOB_CHECKPOINT, executable, logs_folder, main_job_checkpoint, run_flags, run_logged
from .errors import EvaluationError
from .grid import check_run_options
from .registry import AMOUNT, CLOSED_LOOP, EXPERIMENTS, LOOP_REPLAN_HZ, PREPARED_PLACEHOLDER, VISUAL


def _check_names(only: list[str] | None, table: dict, what: str) -> None:
    unknown = set(only or []) - set(table)
    if unknown:
        raise EvaluationError(f"unknown {what}(s) {sorted(unknown)}; valid: {sorted(table)}")


def _grid_eval(checkpoint, split, *, seed: int, trials: int, output: Path, workers, ray_address,
               runs_dir: Path) -> list[str]:
    """The ``lerobot-particle grid-eval`` command line of ``split`` for ``checkpoint`` into ``output``
    (``registry.PREPARED_PLACEHOLDER``: the main job's prepared dataset, ``<runs_dir>/prepared``)."""
    prepared = str(runs_dir / "prepared")
    args = [prepared if a == PREPARED_PLACEHOLDER else a for a in split.grid_eval_args(seed=seed, trials=trials)]
    return [executable("lerobot-particle"), "grid-eval", f"--policy.path={checkpoint}", *args, "--output", str(output),
            *run_flags(workers, ray_address)]


def run_experiments(runs: str, *, seed: int = 0, trials: int = 4, only: list[str] | None = None,
                    workers: int | None = None, ray_address: str | None = None) -> dict:
    """``registry.EXPERIMENTS`` (or the names in ``only``) on the Franka, each into
    ``<runs>/<name>/report.json``. ``workers`` / ``ray_address``: as ``grid-eval``'s, for each."""
    check_run_options(trials=trials, workers=workers, ray_address=ray_address)
    _check_names(only, EXPERIMENTS, "experiment")
    runs_dir = Path(runs)
    chosen = {name: split for name, split in EXPERIMENTS.items() if not only or name in only}
    jobs = {split.job: job_folder(runs_dir, split.job) for split in chosen.values()}  # a missing job fails first
    logs = logs_folder(runs_dir)
    times = {}
    for name, split in chosen.items():
        job = jobs[split.job]
        cmd = _grid_eval(main_job_checkpoint(job), split, seed=seed, trials=split.trials or trials, output=runs_dir / name,
                         workers=workers, ray_address=ray_address, runs_dir=job)
        times[name] = run_logged(cmd, logs / f"{name}.log")
    return times


def job_folder(runs_dir: Path, job: str | None) -> Path:
    """The run folder of a split's ``job`` (``registry.Split.job``): ``runs_dir`` itself, or its sub-folder,
    which must hold a trained main job (an :class:`EvaluationError` naming the command that makes it)."""
    if job is None:
        main_job_checkpoint(runs_dir)
        return runs_dir
    folder = runs_dir / job
    if not (folder / MAIN_JOB_CHECKPOINT).is_dir():
        from .registry import AMOUNT_JOB, AMOUNT_JOB_FLAGS, OBSTACLE_JOB, TABLE_JOB

        data = {TABLE_JOB: "--placement table", OBSTACLE_JOB: "--obstacles none box bottle shelf",
                AMOUNT_JOB: AMOUNT_JOB_FLAGS}.get(job, "")
        how = (f"lerobot-particle main-job {data} --output {folder} --franka-configurations --kinova-configurations "
               "--ur5e-configurations")
        raise EvaluationError(f"{folder / MAIN_JOB_CHECKPOINT}: no trained checkpoint of the job {job!r}; train it first: {how}")
    return folder


LOOP_MODES = ("open", "closed", "closed_segmentation")


def _check_loop(modes: tuple[str, ...], valid: tuple[str, ...], replan_hz) -> None:
    """Some of ``valid`` modes, and a closed loop's rate within the env's 10 Hz."""
    unknown = set(modes) - set(valid)
    if unknown or not modes:
        raise EvaluationError(f"modes {list(modes)}: expected some of {list(valid)}")
    if isinstance(replan_hz, bool) or not isinstance(replan_hz, int | float) or not 0 < replan_hz <= 10:
        raise EvaluationError(f"replan_hz must be in (0, 10] Hz (the env acts at 10 Hz), got {replan_hz!r}")


def run_closed_loop_comparison(runs: str, *, seed: int = 0, trials: int = 4, only: list[str] | None = None,
                               modes: tuple[str, ...] = ("open", "closed"), replan_hz: float = LOOP_REPLAN_HZ,
                               workers: int | None = None, ray_address: str | None = None) -> dict:
    """The main job's particle checkpoint open loop (the thesis) and closed loop (``replan_hz``)
    on ``registry.CLOSED_LOOP``'s splits and seeds, Franka, into
    ``<runs>/loop_<split>/<mode>/report.json``; modes (:data:`LOOP_MODES`): ``open``, ``closed``
    (the clouds re-read through the pixel tracker) and ``closed_segmentation`` (through each
    frame's segmentation buffer, the closed loop before the tracker)."""
    check_run_options(trials=trials, workers=workers, ray_address=ray_address)
    _check_names(only, CLOSED_LOOP, "split")
    _check_loop(modes, LOOP_MODES, replan_hz)
    runs_dir = Path(runs)
    checkpoint, logs = main_job_checkpoint(runs_dir), logs_folder(runs_dir)
    times = {}
    for name, split in CLOSED_LOOP.items():
        if only and name not in only:
            continue
        for mode in modes:
            cmd = _grid_eval(checkpoint, split, seed=seed, trials=split.trials or trials,
                             output=runs_dir / f"loop_{name}" / mode, workers=workers, ray_address=ray_address,
                             runs_dir=runs_dir)
            if mode != "open":
                cmd += ["--policy-override", f"replan_hz={float(replan_hz)}"]
            if mode == "closed_segmentation":
                cmd += ["--perception", "segmentation"]
            times[f"{name}/{mode}"] = run_logged(cmd, logs / f"loop_{name}_{mode}.log")
    return times


AMOUNT_MODES = ("open", "closed")


def run_amount_comparison(runs: str, *, seed: int = 0, only: list[str] | None = None,
                          modes: tuple[str, ...] = AMOUNT_MODES, configurations: list[str] | None = None,
                          replan_hz: float = LOOP_REPLAN_HZ, workers: int | None = None,
                          ray_address: str | None = None, conditioned: bool = False, variant: str | None = None,
                          policy_overrides: list[str] | None = None) -> dict:
    """The main job's particle checkpoint asked for amounts (``registry.AMOUNT``: fill x share asked),
    open loop (it pours what its plan pours) and closed loop (it watches the cup fill from the camera
    above it and ends the pour at the amount, policy/amount.py), Franka, into
    ``<runs>/amount_<split>/<mode>/report.json``. ``configurations``: fewer than the splits' own.
    ``conditioned``: the amount job's checkpoint instead (``<runs>/amount_job``, conditioned on the request),
    into ``<runs>/amount_conditioned_<split>/<mode>``. ``variant`` (``registry.AMOUNT_VARIANTS``: the reference,
    Table 5.4's variants): that part changed, into ``<runs>/amount_<variant>_<split>/<mode>``.
    ``policy_overrides``: ``KEY=VALUE`` items for grid-eval's ``--policy-override``, every trial."""
    from .registry import AMOUNT_JOB

    check_run_options(workers=workers, ray_address=ray_address)
    _check_names(only, AMOUNT, "split")
    _check_loop(modes, AMOUNT_MODES, replan_hz)
    amount_variant_split(next(iter(AMOUNT.values())), variant)  # an unknown variant fails before anything runs
    runs_dir = Path(runs)
    job = job_folder(runs_dir, AMOUNT_JOB if conditioned else None)
    checkpoint, logs = main_job_checkpoint(job), logs_folder(runs_dir)
    prefix = ("amount_conditioned" if conditioned else "amount") + (f"_{variant}" if variant else "")
    times = {}
    for name, split in AMOUNT.items():
        if only and name not in only:
            continue
        if configurations:
            split = dataclasses.replace(split, configurations=tuple(configurations))
        split = amount_variant_split(split, variant)
        for mode in modes:
            cmd = _grid_eval(checkpoint, split, seed=seed, trials=split.trials, output=runs_dir / f"{prefix}_{name}" / mode,
                             workers=workers, ray_address=ray_address, runs_dir=job)
            cmd += [arg for item in policy_overrides or [] for arg in ("--policy-override", item)]
            if mode == "closed":
                cmd += ["--policy-override", f"replan_hz={float(replan_hz)}"]
            times[f"{name}/{mode}"] = run_logged(cmd, logs / f"{prefix}_{name}_{mode}.log")
    return times


def amount_variant_split(split, variant: str | None):
    """An amount cell's ``split`` with ``registry.AMOUNT_VARIANTS[variant]``'s grid-eval flags (None: the default)."""
    from .registry import AMOUNT_VARIANTS

    if variant is None:
        return split
    if variant not in AMOUNT_VARIANTS:
        raise EvaluationError(f"variant {variant!r}: expected one of {sorted(AMOUNT_VARIANTS)} (or none: the default)")
    return dataclasses.replace(split, flags=(*split.flags, *AMOUNT_VARIANTS[variant][1]))


def run_baseline_comparison(runs: str, baseline_checkpoint: str, *, seed: int = 0, only: list[str] | None = None,
                            trial_scale: float = 1.0, policies: tuple[str, ...] = ("particle", "baseline"),
                            baseline_overrides: list[str] | None = None, workers: int | None = None,
                            ray_address: str | None = None) -> dict:
    """Thesis 5.4-5.5 in gym_pour: the visual baseline (``baseline_checkpoint``, e.g. LeRobot's
    ``diffusion`` trained on ``record-robot-demos``) and the main job's particle checkpoint on
    ``registry.VISUAL``'s splits and seeds, into ``<runs>/visual_<split>/<policy>/report.json``.
    ``baseline_overrides``: ``KEY=VALUE`` config overrides for the baseline (e.g. its sampler)."""
    check_run_options(workers=workers, ray_address=ray_address)
    if isinstance(trial_scale, bool) or not isinstance(trial_scale, int | float) or not trial_scale > 0:
        raise EvaluationError(f"trial scale must be a positive number, got {trial_scale!r}")
    runs_dir = Path(runs)
    checkpoints = {"particle": runs_dir / MAIN_JOB_CHECKPOINT,
                   "baseline": Path(baseline_checkpoint)}
    unknown = set(policies) - set(checkpoints)
    if unknown:
        raise EvaluationError(f"unknown policies {sorted(unknown)}; valid: {sorted(checkpoints)}")
    for name in policies:
        if not (checkpoints[name] / "config.json").is_file():
            raise EvaluationError(f"{checkpoints[name]}: no checkpoint (config.json); train it first "
                                  f"(docs/experiments.md)")
    _check_names(only, VISUAL, "split")
    logs = logs_folder(runs_dir)
    times = {}
    for split_name, split in VISUAL.items():
        if only and split_name not in only:
            continue
        trials = max(1, round(split.trials * trial_scale))
        for name in policies:
            cmd = _grid_eval(checkpoints[name], split, seed=seed, trials=trials,
                             output=runs_dir / f"visual_{split_name}" / name, workers=workers, ray_address=ray_address,
                             runs_dir=runs_dir)
            if name == "baseline":
                cmd += [arg for item in baseline_overrides or [] for arg in ("--policy-override", item)]
            times[f"{split_name}/{name}"] = run_logged(cmd, logs / f"visual_{split_name}_{name}.log")
    return times
