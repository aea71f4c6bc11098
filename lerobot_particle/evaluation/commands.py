"""The project's own command lines, run as a user runs them: ``lerobot-particle``, ``lerobot-train``."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from .errors import EvaluationError

#: Where the main job leaves its checkpoint, relative to its run folder (``lerobot-train``'s last save).
MAIN_JOB_CHECKPOINT = Path("train", "checkpoints", "last", "pretrained_model")
#: ``datasets``' warning when LeRobot asks for progress bars the environment disabled (a -W filter)
QUIET_BARS_WARNING = "ignore:Cannot enable progress bars:UserWarning"


def executable(name: str) -> str:
    """``name``'s console script beside this Python (the same environment), else on PATH."""
    here = Path(sys.executable).with_name(name)
    return str(here) if here.exists() else (shutil.which(name) or name)


def run_logged(cmd: list[str], log: Path, extra_env: dict[str, str] | None = None) -> float:
    """Run a command (with ``extra_env`` set), tee its output to ``log``; raise with the log's tail if
    it fails. Returns seconds."""
    # One torch thread: on a small CPU, a second thread stalls whenever anything else holds a core.
    # No `datasets` progress bars: a "Map" bar per dataset opened is hundreds of lines between ours.
    # A fixed string hash: LeRobot orders an episode's task list and stats.json's keys through sets.
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
           "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1"),
           "PYTHONHASHSEED": os.environ.get("PYTHONHASHSEED", "0"),
           "HF_DATASETS_DISABLE_PROGRESS_BARS": os.environ.get("HF_DATASETS_DISABLE_PROGRESS_BARS", "1"),
           # LeRobot re-enables the bars after each metadata write; `datasets` then warns that it may not
           "PYTHONWARNINGS": ",".join(filter(None, [os.environ.get("PYTHONWARNINGS"), QUIET_BARS_WARNING])),
           **(extra_env or {})}
    print("$ " + " ".join(cmd), flush=True)
    t0 = time.perf_counter()
    with log.open("w") as f:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
        in_noise = False  # LeRobot prints a long traceback when torchcodec cannot load (no FFmpeg)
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
        text = log.read_text()
        ours = [line for line in text.splitlines() if line.startswith(("lerobot-particle ", "lerobot-train")) and
                ": error: " in line]
        if proc.returncode == 2 and ours:  # the step refused its input: its own one line says why
            raise EvaluationError(f"{Path(cmd[0]).name} {cmd[1] if len(cmd) > 1 else ''} failed: "
                                  f"{ours[-1].split(': error: ', 1)[1]} (log: {log})")
        raise RuntimeError(f"step failed ({proc.returncode}): {' '.join(cmd)}\n--- {log} ---\n{text[-3000:]}")
    return time.perf_counter() - t0


def run_flags(workers: int | None, ray_address: str | None) -> list[str]:
    """``grid-eval`` flags that spread each evaluation's trials over workers or a Ray cluster."""
    return ([f"--workers={workers}"] if workers is not None else []) + \
        ([f"--ray-address={ray_address}"] if ray_address is not None else [])


def main_job_checkpoint(runs_dir: Path) -> Path:
    """The main job's particle checkpoint in ``runs_dir`` (an :class:`EvaluationError` if it has none)."""
    checkpoint = runs_dir / MAIN_JOB_CHECKPOINT
    if not checkpoint.is_dir():
        raise EvaluationError(f"{checkpoint}: no trained checkpoint; run the main job first (make demo)")
    return checkpoint


def logs_folder(runs_dir: Path) -> Path:
    """``<runs_dir>/logs``, created."""
    logs = runs_dir / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    return logs
