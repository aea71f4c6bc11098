"""``lerobot-particle pipeline``: the main job, end to end, through the real command lines.

collect human demonstrations (PourHuman-v0) -> prepare -> ``lerobot-train --policy.type=particle``
-> grid evaluation on the Franka (24 configurations) and the Kinova (row 2, no retraining)
-> the success tables. Every step's wall time goes to ``<output>/pipeline.json``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from .baseline.record import BASELINE_CONFIGURATIONS
from .evaluation.errors import EvaluationError
from .evaluation.protocol import KINOVA_ROW2


@dataclass
class PipelineConfig:
    output: str = "runs/main"
    seed: int = 0
    demos: int = 50
    val_demos: int = 9
    # 6000 since the main job had to fit 45 minutes on the 2-core CPU (8000 before: 32 min of training
    # alone); what the 2000 steps less cost, on the same data and seed: docs/results/main_job_6000.md
    train_steps: int = 6000
    batch_size: int = 16
    trials: int = 4
    grains: int = 60
    franka_configurations: list | None = None  # None: all 24
    kinova_configurations: list | None = None  # None: row 2 (thesis 5.6)
    ur5e_configurations: list | None = None  # None: all 24 ([] skips the UR5e)
    resume: bool = False  # keep the steps whose outputs already exist
    # demonstrations at continuous placements (collect --position-jitter); None: collect's default (3 mm)
    position_jitter_m: float | None = None
    # the cup frame's origin (prepare --cup-centre, --policy.cup_centre): "mean" (thesis 4.3.1) or "axis"
    # (the cup's symmetry axis). Measured on the same data, steps and seed: Franka grid 62/96 vs 52/96,
    # Kinova row 2 21/24 vs 15/24 (docs/results/data_and_frame.md)
    cup_centre: str = "axis"
    # what the generated rigid motion turns about (--policy.rigid_reference): "centroid" (the observed
    # cloud's) or "axis" (on the bottle's symmetry axis; policy/rigid_motion.py)
    rigid_reference: str = "axis"
    # worker processes of collect and of each grid evaluation (collect / grid-eval --workers); None: one
    # per CPU. The dataset and the reports are the same for any number (seeded per demonstration, per trial)
    workers: int | None = None
    # lerobot-train --num_workers. 0 (the default): the batches load in the training process (LeRobot
    # turns each (100, 25, 3) track from nested lists into a tensor: a third of a step), 0.24 s per
    # step on the 2-core AMD EPYC, the same in every measurement. 1 loads them on the second core:
    # 0.175 s per step in one measurement, 0.26-0.28 s in three later ones on the same machine (the
    # training process then ran slower itself). The data order is the same for any number (LeRobot's
    # sampler is seeded), torch's global RNG, which draws the noise, is not: 0 and 1 train different
    # (equally seeded) checkpoints
    train_loader_workers: int = 0

    def __post_init__(self):
        checks = {"--demos": (self.demos, self.demos >= 1, "at least 1"),
                  "--val-demos": (self.val_demos, 0 <= self.val_demos < self.demos, f"between 0 and {self.demos - 1}"),
                  "--train-steps": (self.train_steps, self.train_steps >= 1, "at least 1"),
                  "--trials": (self.trials, self.trials >= 1, "at least 1"),
                  "--grains": (self.grains, self.grains >= 1, "at least 1"),
                  "--seed": (self.seed, self.seed >= 0, "0 or more"),
                  "--batch-size": (self.batch_size, self.batch_size >= 1, "at least 1"),
                  "--workers": (self.workers, self.workers is None or self.workers >= 1, "at least 1"),
                  "--train-loader-workers": (self.train_loader_workers, self.train_loader_workers >= 0, "0 or more")}
        for flag, (value, ok, expected) in checks.items():
            if not ok:
                raise EvaluationError(f"{flag} {value}: must be {expected}")
        from gym_pour.tasks import MAX_POSITION_JITTER_M

        from .geometry import CUP_CENTRES

        if self.cup_centre not in CUP_CENTRES:
            raise EvaluationError(f"--cup-centre {self.cup_centre!r}: must be one of {list(CUP_CENTRES)}")
        from .policy.rigid_motion import RIGID_REFERENCES

        if self.rigid_reference not in RIGID_REFERENCES:
            raise EvaluationError(f"--rigid-reference {self.rigid_reference!r}: must be one of {list(RIGID_REFERENCES)}")

        jitter = self.position_jitter_m
        if jitter is not None and (isinstance(jitter, bool) or not isinstance(jitter, int | float)
                                   or not 0.0 <= jitter <= MAX_POSITION_JITTER_M):
            raise EvaluationError(f"--position-jitter {jitter}: must be metres in [0, {MAX_POSITION_JITTER_M:.2f}] "
                                  f"(0.003: around the grid points; {MAX_POSITION_JITTER_M:.2f}: anywhere between them)")


def _exe(name: str) -> str:
    here = Path(sys.executable).with_name(name)
    return str(here) if here.exists() else (shutil.which(name) or name)


def _run(cmd: list[str], log: Path) -> float:
    """Run a command, tee its output to ``log``; raise with the log's tail if it fails."""
    # One torch thread: on a small CPU, a second thread stalls whenever anything else holds a core.
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
           "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
    print("$ " + " ".join(cmd), flush=True)
    t0 = time.perf_counter()
    with log.open("w") as f:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
        in_noise = False  # LeRobot prints a long traceback when torchcodec cannot load (no FFmpeg here)
        for line in proc.stdout:
            f.write(line)
            if "libtorchcodec" in line and not in_noise:
                in_noise = True
            if not in_noise:
                sys.stdout.write(line)
            if "end of libtorchcodec loading traceback" in line or "Falling back to 'pyav'" in line:
                in_noise = False
        proc.wait()
    if proc.returncode != 0:
        tail = log.read_text()[-3000:]
        raise RuntimeError(f"step failed ({proc.returncode}): {' '.join(cmd)}\n--- {log} ---\n{tail}")
    return time.perf_counter() - t0


def run_pipeline(cfg: PipelineConfig) -> dict:
    out = Path(cfg.output)
    out.mkdir(parents=True, exist_ok=True)
    logs = out / "logs"
    logs.mkdir(exist_ok=True)
    times: dict[str, float] = {}
    particle = _exe("lerobot-particle")
    t_all = time.perf_counter()

    raw, prepared, train = out / "raw", out / "prepared", out / "train"
    if not (cfg.resume and raw.exists()):
        times["collect_s"] = _run([particle, "collect", "--output", str(raw), "--demos", str(cfg.demos),
                                   "--seed", str(cfg.seed), "--grains", str(cfg.grains), "--overwrite",
                                   f"--workers={cfg.workers or os.cpu_count() or 1}",
                                   *([] if cfg.position_jitter_m is None else ["--position-jitter", str(cfg.position_jitter_m)])],
                                  logs / "collect.log")
    if not (cfg.resume and prepared.exists()):
        times["prepare_s"] = _run([particle, "prepare", "--raw", str(raw), "--output", str(prepared),
                                   "--val-demos", str(cfg.val_demos), "--seed", str(cfg.seed), "--overwrite",
                                   "--cup-centre", cfg.cup_centre],
                                  logs / "prepare.log")
    from .data import load_particle_meta

    prepared_centre = load_particle_meta(prepared).source.get("cup_centre", "mean")
    if prepared_centre != cfg.cup_centre:  # a resumed job whose prepared data predate the frame asked for
        raise EvaluationError(f"{prepared} was prepared in the cup frame {prepared_centre!r}, not {cfg.cup_centre!r}; "
                              f"pass --cup-centre {prepared_centre}, or re-run without --resume")
    checkpoint = train / "checkpoints" / "last" / "pretrained_model"
    if cfg.resume and (checkpoint / "config.json").exists():
        trained = json.loads((checkpoint / "config.json").read_text()).get("rigid_reference") or "centroid"
        if trained != cfg.rigid_reference:  # a resumed job whose checkpoint predates the reference asked for
            raise EvaluationError(f"{checkpoint} was trained with rigid_reference {trained!r}, not "
                                  f"{cfg.rigid_reference!r}; pass --rigid-reference {trained}, or re-run without --resume")
    if not (cfg.resume and checkpoint.exists()):

        shutil.rmtree(train, ignore_errors=True)
        meta = load_particle_meta(prepared)
        # format 2 keeps the validation split in <prepared>/validation, out of lerobot-train's sight;
        # older datasets hold both, so the training episodes are named
        episodes = [] if meta.format_version >= 2 else [f"--dataset.episodes={json.dumps(meta.splits['train'])}"]
        times["train_s"] = _run([
            _exe("lerobot-train"), "--policy.type=particle", "--dataset.repo_id=local/pour_prepared",
            f"--dataset.root={prepared}", *episodes,
            "--dataset.video_backend=pyav", "--policy.device=cpu", f"--policy.cup_centre={cfg.cup_centre}",
            f"--policy.rigid_reference={cfg.rigid_reference}", f"--num_workers={cfg.train_loader_workers}",
            "--policy.push_to_hub=false", f"--steps={cfg.train_steps}", f"--batch_size={cfg.batch_size}",
            f"--save_freq={cfg.train_steps}", f"--log_freq={max(1, cfg.train_steps // 20)}", f"--seed={cfg.seed}",
            f"--output_dir={train}", "--job_name=particle_main"], logs / "train.log")
    times["validate_s"] = _run([particle, "validate", f"--policy.path={checkpoint}", f"--dataset.root={prepared}",
                                "--output", str(out / "validation")], logs / "validate.log")
    reports = {}
    for name, robot, configs in (("franka_grid", "franka", cfg.franka_configurations),
                                 ("kinova_row2", "kinova", cfg.kinova_configurations or KINOVA_ROW2),
                                 ("ur5e_grid", "ur5e", cfg.ur5e_configurations)):
        if configs == []:
            continue
        cmd = [particle, "grid-eval", f"--policy.path={checkpoint}", "--robot", robot, "--trials", str(cfg.trials),
               "--seed", str(cfg.seed), "--grains", str(cfg.grains), "--output", str(out / name),
               *_run_flags(cfg.workers or os.cpu_count() or 1, None)]
        if configs:
            cmd += ["--configurations", *configs]
        times[f"{name}_s"] = _run(cmd, logs / f"{name}.log")
        reports[name] = json.loads((out / name / "report.json").read_text())
    times["total_s"] = time.perf_counter() - t_all
    from .provenance import provenance

    summary = {"config": asdict(cfg), "provenance": provenance(cfg.seed), "wall_times_s": times,
               "success": {k: r["summary"] for k, r in reports.items()}}
    (out / "pipeline.json").write_text(json.dumps(summary, indent=2))
    for name in reports:
        print(f"\n== {name} ==")
        print((out / name / "table.txt").read_text())
    print("wall times: " + ", ".join(f"{k[:-2]} {v / 60:.1f} min" for k, v in times.items()))
    return summary


#: The off-grid split: each object uniformly within this many metres (per axis) of its grid point
OFF_GRID_JITTER_M = 0.10
#: The two configurations of the thesis' ablation study (5.3.2) and unseen objects (5.5).
ABLATION_CONFIGURATIONS = ["A1->C1", "A2->C2"]
#: Experiment -> (configurations (None: all 24), grid-eval flags). The thesis ran its ablations
#: and unseen objects on 2 configurations x 4 trials (8 trials: no difference between them could
#: be resolved); here the ablations run on the whole grid (96 trials) and the unseen objects on
#: the 12-configuration subset x 4, on the same trial seeds as the main grid.
EXPERIMENT_FLAGS = {
    "ablation_full": (None, []),
    "ablation_no_rotation": (None, ["--no-rotation-correction"]),
    "ablation_single": (None, ["--single-inference"]),
    "ablation_no_feasibility": (None, ["--no-feasibility-filter"]),
    "random_order": (None, ["--random-point-order"]),
    "cup_white": (list(BASELINE_CONFIGURATIONS), ["--cup", "white"]),
    "cup_green": (list(BASELINE_CONFIGURATIONS), ["--cup", "green"]),
    "cup_yellow": (list(BASELINE_CONFIGURATIONS), ["--cup", "yellow"]),
    "bottle_tall": (list(BASELINE_CONFIGURATIONS), ["--bottle", "tall"]),
    # beyond the thesis: bottle and cup anywhere within 10 cm (per axis) of their grid points,
    # i.e. between the grid points the demonstrations were collected at (+-3 mm)
    "off_grid": (None, ["--position-jitter", str(OFF_GRID_JITTER_M)]),
}


def _run_flags(workers: int | None, ray_address: str | None) -> list[str]:
    """``grid-eval`` flags that spread each evaluation's trials over workers or a Ray cluster."""
    return ([f"--workers={workers}"] if workers is not None else []) + \
        ([f"--ray-address={ray_address}"] if ray_address is not None else [])


def _main_job_checkpoint(runs_dir: Path) -> tuple[Path, Path]:
    """The main job's particle checkpoint in ``runs_dir`` (an :class:`EvaluationError` if it has
    none) and the folder for the evaluations' logs (created)."""
    checkpoint = runs_dir / "train" / "checkpoints" / "last" / "pretrained_model"
    if not checkpoint.is_dir():
        raise EvaluationError(f"{checkpoint}: no trained checkpoint; run the main job first (make demo)")
    logs = runs_dir / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    return checkpoint, logs


def run_experiments(runs: str, *, seed: int = 0, trials: int = 4, only: list[str] | None = None,
                    workers: int | None = None, ray_address: str | None = None) -> dict:
    """The thesis' further experiments with the main job's checkpoint (``<runs>/train``):
    ablations (Table 5.4, and without the feasibility filter), random point order (5.3.1) on the
    24 configurations, unseen cups and bottle (Table 5.6) on the 12-configuration subset.
    Each writes ``<runs>/<experiment>/report.json``; then ``lerobot-particle results``.
    ``workers`` / ``ray_address``: as ``grid-eval --workers / --ray-address``, for each experiment."""
    from .evaluation.grid import check_run_options

    check_run_options(trials=trials, workers=workers, ray_address=ray_address)
    unknown = set(only or []) - set(EXPERIMENT_FLAGS)
    if unknown:
        raise EvaluationError(f"unknown experiment(s) {sorted(unknown)}; valid: {sorted(EXPERIMENT_FLAGS)}")
    runs_dir = Path(runs)
    checkpoint, logs = _main_job_checkpoint(runs_dir)
    particle = _exe("lerobot-particle")
    times = {}
    for name, (configs, flags) in EXPERIMENT_FLAGS.items():
        if only and name not in only:
            continue
        cmd = [particle, "grid-eval", f"--policy.path={checkpoint}", "--robot", "franka", "--trials", str(trials),
               "--seed", str(seed), *flags, "--output", str(runs_dir / name), *_run_flags(workers, ray_address)]
        if configs:
            cmd += ["--configurations", *configs]
        times[name] = _run(cmd, logs / f"{name}.log")
    return times


#: Closed loop against open loop (beyond the thesis; its 6.3): split -> (configurations, grid-eval
#: flags). The perturbations are gym_pour's (docs/gym_pour.md); the main grid checks that the
#: closed loop is no worse where nothing is perturbed.
LOOP_SPLITS = {
    "main": (None, []),  # all 24
    "cup_shift": (list(BASELINE_CONFIGURATIONS), ["--cup-shift", '{"offset_m": [0.05, 0.0], "at": "tilt_onset"}']),
    "grasp_slip": (list(BASELINE_CONFIGURATIONS),
                   ["--grasp-slip", '{"offset_m": [0.0, 0.0, -0.015], "rotation_deg": [0.0, 10.0, 0.0], "at": 5}']),
    "first_frame_noise": (list(BASELINE_CONFIGURATIONS), ["--first-frame-noise", "5"]),
    "cup_yellow": (list(BASELINE_CONFIGURATIONS), ["--cup", "yellow"]),
    "bottle_tall": (list(BASELINE_CONFIGURATIONS), ["--bottle", "tall"]),
}
#: the closed loop's rate in these runs (Hz; the env acts at 10 Hz)
LOOP_REPLAN_HZ = 5.0


def run_closed_loop_comparison(runs: str, *, seed: int = 0, trials: int = 4, only: list[str] | None = None,
                               modes: tuple[str, ...] = ("open", "closed"), replan_hz: float = LOOP_REPLAN_HZ,
                               workers: int | None = None, ray_address: str | None = None) -> dict:
    """The main job's particle checkpoint open loop (the thesis) and closed loop
    (``replan_hz``) on the same splits and seeds, Franka. Writes
    ``<runs>/loop_<split>/<open|closed>/report.json``; then ``lerobot-particle results``."""
    from .evaluation.grid import check_run_options

    check_run_options(trials=trials, workers=workers, ray_address=ray_address)
    unknown = set(only or []) - set(LOOP_SPLITS)
    if unknown:
        raise EvaluationError(f"unknown split(s) {sorted(unknown)}; valid: {sorted(LOOP_SPLITS)}")
    unknown = set(modes) - {"open", "closed"}
    if unknown or not modes:
        raise EvaluationError(f"modes {list(modes)}: expected 'open' and/or 'closed'")
    if isinstance(replan_hz, bool) or not isinstance(replan_hz, int | float) or not 0 < replan_hz <= 10:
        raise EvaluationError(f"replan_hz must be in (0, 10] Hz (the env acts at 10 Hz), got {replan_hz!r}")
    runs_dir = Path(runs)
    checkpoint, logs = _main_job_checkpoint(runs_dir)
    particle = _exe("lerobot-particle")
    times = {}
    for split, (configs, flags) in LOOP_SPLITS.items():
        if only and split not in only:
            continue
        for mode in modes:
            cmd = [particle, "grid-eval", f"--policy.path={checkpoint}", "--robot", "franka", "--trials", str(trials),
                   "--seed", str(seed), *flags, "--output", str(runs_dir / f"loop_{split}" / mode),
                   *_run_flags(workers, ray_address)]
            if configs:
                cmd += ["--configurations", *configs]
            if mode == "closed":
                cmd += ["--policy-override", f"replan_hz={float(replan_hz)}"]
            times[f"{split}/{mode}"] = _run(cmd, logs / f"loop_{split}_{mode}.log")
    return times


#: Thesis 5.4-5.5: the visual baseline and the particle policy on identical seeds. Split ->
#: (configurations, grid-eval flags, trials per configuration).
BASELINE_SPLITS = {
    "subset": (list(BASELINE_CONFIGURATIONS), [], 2),  # A->B, A->C, B->C (5.4), both rows
    "cup_white": (list(BASELINE_CONFIGURATIONS), ["--cup", "white"], 4),
    "cup_green": (list(BASELINE_CONFIGURATIONS), ["--cup", "green"], 4),
    "cup_yellow": (list(BASELINE_CONFIGURATIONS), ["--cup", "yellow"], 4),
    "bottle_tall": (list(BASELINE_CONFIGURATIONS), ["--bottle", "tall"], 4),
    "table_dark": (list(BASELINE_CONFIGURATIONS), ["--appearance", "table_dark"], 4),
    "table_texture": (list(BASELINE_CONFIGURATIONS), ["--appearance", "table_texture"], 4),
    "background": (list(BASELINE_CONFIGURATIONS), ["--appearance", "background"], 4),
    "lighting": (list(BASELINE_CONFIGURATIONS), ["--appearance", "lighting"], 4),
}


def run_baseline_comparison(runs: str, baseline_checkpoint: str, *, seed: int = 0, only: list[str] | None = None,
                            trial_scale: float = 1.0, policies: tuple[str, ...] = ("particle", "baseline"),
                            baseline_overrides: list[str] | None = None, workers: int | None = None,
                            ray_address: str | None = None) -> dict:
    """Thesis 5.4-5.5 in gym_pour: the visual baseline (``baseline_checkpoint``, e.g. LeRobot's
    ``diffusion`` trained on ``record-robot-demos``) and the main job's particle checkpoint on
    the same splits and seeds. Writes ``<runs>/visual_<split>/<policy>/report.json``.
    ``baseline_overrides``: ``KEY=VALUE`` config overrides for the baseline (e.g. its sampler).
    ``workers`` / ``ray_address``: as ``grid-eval --workers / --ray-address``, for each evaluation."""
    from .evaluation.grid import check_run_options

    check_run_options(workers=workers, ray_address=ray_address)
    if isinstance(trial_scale, bool) or not isinstance(trial_scale, int | float) or not trial_scale > 0:
        raise EvaluationError(f"trial scale must be a positive number, got {trial_scale!r}")
    runs_dir = Path(runs)
    checkpoints = {"particle": runs_dir / "train" / "checkpoints" / "last" / "pretrained_model",
                   "baseline": Path(baseline_checkpoint)}
    unknown = set(policies) - set(checkpoints)
    if unknown:
        raise EvaluationError(f"unknown policies {sorted(unknown)}; valid: {sorted(checkpoints)}")
    for name in policies:
        if not (checkpoints[name] / "config.json").is_file():
            raise EvaluationError(f"{checkpoints[name]}: no checkpoint (config.json); train it first "
                                    f"(docs/experiments.md)")
    unknown = set(only or []) - set(BASELINE_SPLITS)
    if unknown:
        raise EvaluationError(f"unknown split(s) {sorted(unknown)}; valid: {sorted(BASELINE_SPLITS)}")
    logs = runs_dir / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    particle = _exe("lerobot-particle")
    times = {}
    for split, (configs, flags, trials) in BASELINE_SPLITS.items():
        if only and split not in only:
            continue
        for name in policies:
            out = runs_dir / f"visual_{split}" / name
            cmd = [particle, "grid-eval", f"--policy.path={checkpoints[name]}", "--robot", "franka",
                   "--trials", str(max(1, round(trials * trial_scale))), "--seed", str(seed),
                   "--configurations", *configs, *flags, "--output", str(out), *_run_flags(workers, ray_address)]
            if name == "baseline":
                cmd += [arg for item in baseline_overrides or [] for arg in ("--policy-override", item)]
            times[f"{split}/{name}"] = _run(cmd, logs / f"visual_{split}_{name}.log")
    return times
