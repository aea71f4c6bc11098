"""``lerobot-particle main-job`` (``make demo``): the main job, end to end, through the real command lines.

collect human demonstrations (PourHuman-v0) -> prepare -> ``lerobot-train --policy.type=particle``
-> validate -> the main job's grids (``registry.MAIN_JOB``: the Franka grid, the Kinova's row 2,
the UR5e grid, each the full task and the lifted protocol; one checkpoint, no retraining) -> the
success tables. Every step's wall time, the
machine, the commit and the content hashes of the dataset and checkpoint go to
``<output>/pipeline.json``.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from .commands import MAIN_JOB_CHECKPOINT, executable, run_flags, run_logged
from .errors import EvaluationError
from .registry import MAIN_JOB


@dataclass
class MainJobConfig:
    output: str = "runs/main"
    seed: int = 0
    demos: int = 50
    val_demos: int = 9
    train_steps: int = 6000  # so that the job fits 45 min on a 2-core CPU (docs/history.md, step 14)
    batch_size: int = 16
    # trials per configuration of every grid: 2 keeps both protocols on all three arms within 45 min
    # of a 2-core CPU (a full-task trial is about 27 s of simulated time; docs/history.md, step 21)
    trials: int = 2
    grains: int = 60
    # the protocols the grids run (registry.MAIN_JOB): the full task and the lifted one
    protocols: tuple = ("full", "lifted")
    # None: the split's own (registry.MAIN_JOB: all 24, the Kinova's row 2 (thesis 5.6), all 24); [] skips the arm
    franka_configurations: list | None = None
    kinova_configurations: list | None = None
    ur5e_configurations: list | None = None
    resume: bool = False  # keep the steps whose outputs already exist
    # demonstrations at continuous placements (collect --position-jitter); None: collect's default (3 mm)
    position_jitter_m: float | None = None
    # collect --placement: "grid" or "table" (anywhere on the table but its held-out corner)
    placement: str = "grid"
    # collect --obstacles: one drawn per demonstration ("none", "box", "bottle", "shelf"); (): nothing in the way
    obstacles: tuple = ()
    # collect --fills / --pour-amounts: one fill level and one share drawn per demonstration, and the model
    # conditioned on them (beyond the thesis, its 6.3); (): the grains of --grains, all of it poured
    fills: tuple = ()
    pour_amounts: tuple = ()
    # lerobot-train --policy.rigid_translation_scale_m (x, y, z metres; None: the policy's default): the motions
    # the model learns must stay within it (a human lifting the bottle over a box goes higher than 0.2 m)
    rigid_translation_scale_m: tuple | None = None
    # the cup frame's origin (prepare --cup-centre, --policy.cup_centre): "mean" (thesis 4.3.1) or "axis"
    # (the cup's symmetry axis; docs/policy.md)
    cup_centre: str = "axis"
    # what the generated rigid motion turns about (--policy.rigid_reference): "centroid" (the observed
    # cloud's) or "axis" (on the bottle's symmetry axis; policy/rigid_motion.py)
    rigid_reference: str = "axis"
    # worker processes of collect and of each grid evaluation (collect / grid-eval --workers); None: one
    # per CPU. The dataset and the reports are the same for any number (seeded per demonstration, per trial)
    workers: int | None = None
    # lerobot-train --num_workers: 0 loads the batches in the training process, steadier than a loader
    # process on 2 cores (docs/history.md, step 14). 0 and 1 train different checkpoints: torch's global RNG, which
    # draws the noise, is not shared with loader workers
    train_loader_workers: int = 0
    # collect --tracker: "pixel" (the OpenCV tracker on the rendered RGB-D video) or "simulated" (the true
    # poses plus a noise model, the datasets before the pixel tracker)
    tracker: str = "pixel"

    def __post_init__(self):
        self.protocols = tuple(self.protocols)
        if not self.protocols or any(p not in ("full", "lifted") for p in self.protocols):
            raise EvaluationError(f"--protocols {list(self.protocols)}: expected one or both of 'full', 'lifted'")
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

        from ..geometry import CUP_CENTRES

        if self.cup_centre not in CUP_CENTRES:
            raise EvaluationError(f"--cup-centre {self.cup_centre!r}: must be one of {list(CUP_CENTRES)}")
        from ..policy.rigid_motion import RIGID_REFERENCES

        if self.rigid_reference not in RIGID_REFERENCES:
            raise EvaluationError(f"--rigid-reference {self.rigid_reference!r}: must be one of {list(RIGID_REFERENCES)}")

        if self.placement not in ("grid", "table"):
            raise EvaluationError(f"--placement {self.placement!r}: must be 'grid' or 'table'")
        if self.tracker not in ("pixel", "simulated"):
            raise EvaluationError(f"--tracker {self.tracker!r}: must be 'pixel' or 'simulated'")
        jitter = self.position_jitter_m
        if jitter is not None and (isinstance(jitter, bool) or not isinstance(jitter, int | float)
                                   or not 0.0 <= jitter <= MAX_POSITION_JITTER_M):
            raise EvaluationError(f"--position-jitter {jitter}: must be metres in [0, {MAX_POSITION_JITTER_M:.2f}] "
                                  f"(0.003: around the grid points; {MAX_POSITION_JITTER_M:.2f}: anywhere between them)")


def run_main_job(cfg: MainJobConfig) -> dict:
    out = Path(cfg.output)
    blocking = next((p for p in (out, *out.parents) if p.exists() and not p.is_dir()), None)
    if blocking is not None:
        raise EvaluationError(f"--output {cfg.output}: {blocking} is a file, not a folder; name a folder for the "
                              "job's run (e.g. runs/main)")
    if cfg.resume and (out / "raw").exists() and not (out / "prepared").exists():  # prepare will read it
        from ..data import ParticleDataError
        from ..data.dataset_files import check_lerobot_dataset_files

        try:
            check_lerobot_dataset_files(out / "raw", kind="raw")
        except ParticleDataError as exc:
            raise EvaluationError(f"--resume: {out / 'raw'} is no complete raw dataset (an interrupted collect?): "
                                  f"{exc}; remove it and resume, or run without --resume") from None
    out.mkdir(parents=True, exist_ok=True)
    logs = out / "logs"
    logs.mkdir(exist_ok=True)
    times: dict[str, float] = {}
    particle = executable("lerobot-particle")
    t_all = time.perf_counter()

    raw, prepared, train = out / "raw", out / "prepared", out / "train"
    if not (cfg.resume and raw.exists()):
        times["collect_s"] = run_logged([particle, "collect", "--output", str(raw), "--demos", str(cfg.demos),
                                         "--seed", str(cfg.seed), "--grains", str(cfg.grains), "--overwrite",
                                         "--tracker", cfg.tracker, f"--workers={cfg.workers or os.cpu_count() or 1}",
                                         *([] if cfg.position_jitter_m is None else ["--position-jitter", str(cfg.position_jitter_m)]),
                                         "--placement", cfg.placement,
                                         *(["--obstacles", *cfg.obstacles] if cfg.obstacles else []),
                                         *(["--fills", *map(str, cfg.fills)] if cfg.fills else []),
                                         *(["--pour-amounts", *map(str, cfg.pour_amounts)] if cfg.pour_amounts else [])],
                                        logs / "collect.log")
    if not (cfg.resume and prepared.exists()):
        times["prepare_s"] = run_logged([particle, "prepare", "--raw", str(raw), "--output", str(prepared),
                                         "--val-demos", str(cfg.val_demos), "--seed", str(cfg.seed), "--overwrite",
                                         "--cup-centre", cfg.cup_centre],
                                        logs / "prepare.log")
    from ..data import load_particle_meta

    prepared_centre = load_particle_meta(prepared).source.get("cup_centre", "mean")
    if prepared_centre != cfg.cup_centre:  # a resumed job whose prepared data predate the frame asked for
        raise EvaluationError(f"{prepared} was prepared in the cup frame {prepared_centre!r}, not {cfg.cup_centre!r}; "
                              f"pass --cup-centre {prepared_centre}, or re-run without --resume")
    checkpoint = out / MAIN_JOB_CHECKPOINT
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
        times["train_s"] = run_logged([
            executable("lerobot-train"), "--policy.type=particle", "--dataset.repo_id=local/pour_prepared",
            f"--dataset.root={prepared}", *episodes,
            "--dataset.video_backend=pyav", "--policy.device=cpu", f"--policy.cup_centre={cfg.cup_centre}",
            f"--policy.rigid_reference={cfg.rigid_reference}", f"--num_workers={cfg.train_loader_workers}",
            *([] if cfg.rigid_translation_scale_m is None else
              [f"--policy.rigid_translation_scale_m={json.dumps([float(v) for v in cfg.rigid_translation_scale_m])}"]),
            "--policy.push_to_hub=false", f"--steps={cfg.train_steps}", f"--batch_size={cfg.batch_size}",
            f"--save_freq={cfg.train_steps}", f"--log_freq={max(1, cfg.train_steps // 20)}", f"--seed={cfg.seed}",
            f"--output_dir={train}", "--job_name=particle_main"], logs / "train.log",
            extra_env={"TQDM_MININTERVAL": os.environ.get("TQDM_MININTERVAL", "10")})  # the bar every 10 s, not every step
    times["validate_s"] = run_logged([particle, "validate", f"--policy.path={checkpoint}", f"--dataset.root={prepared}",
                                      "--output", str(out / "validation")], logs / "validate.log")
    reports = {}
    chosen = {"franka": cfg.franka_configurations, "kinova": cfg.kinova_configurations, "ur5e": cfg.ur5e_configurations}
    for name, split in MAIN_JOB.items():
        configs = chosen[split.robot]
        if split.protocol not in cfg.protocols:
            continue
        if configs == []:
            continue
        cmd = [particle, "grid-eval", f"--policy.path={checkpoint}", "--robot", split.robot, "--protocol", split.protocol,
               "--trials", str(cfg.trials),
               "--seed", str(cfg.seed), "--grains", str(cfg.grains), "--output", str(out / name),
               *run_flags(cfg.workers or os.cpu_count() or 1, None)]
        configs = configs or split.configurations
        if configs:
            cmd += ["--configurations", *configs]
        times[f"{name}_s"] = run_logged(cmd, logs / f"{name}.log")
        reports[name] = json.loads((out / name / "report.json").read_text())
    times["total_s"] = time.perf_counter() - t_all
    from ..data.raw import load_raw_meta
    from ..provenance import CHECKPOINT_CONTENT, DATASET_CONTENT, content_sha256, provenance

    # paths relative to the run folder, so that the record reads the same on any machine
    summary = {"config": {**asdict(cfg), "output": "."}, "provenance": provenance(cfg.seed), "wall_times_s": times,
               "paths": {name: str(path.relative_to(out)) for name, path in
                         (("raw", raw), ("prepared", prepared), ("checkpoint", checkpoint))},
               "sha256": {"raw": content_sha256(raw, DATASET_CONTENT), "prepared": content_sha256(prepared, DATASET_CONTENT),
                          "checkpoint": content_sha256(checkpoint, CHECKPOINT_CONTENT)},
               # the tracks against the simulator's truth, as collect measured them (meta/particle_raw.json)
               "tracking": (load_raw_meta(raw).source or {}).get("tracking"),
               "success": {k: r["summary"] for k, r in reports.items()}}
    (out / "pipeline.json").write_text(json.dumps(summary, indent=2))
    for name in reports:
        print(f"\n== {name} ==")
        print((out / name / "table.txt").read_text())
    print("wall times: " + ", ".join(f"{k[:-2]} {v / 60:.1f} min" for k, v in times.items()))
    return summary
