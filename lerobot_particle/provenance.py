"""Provenance stamped on every measured result (benchmarks, evaluations): machine, commit, time, seed."""

from __future__ import annotations

import datetime
import os
import platform
import subprocess


def provenance(seed: int | None = None) -> dict:
    try:
        here = os.path.dirname(os.path.abspath(__file__))
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=10,
                                cwd=here).stdout.strip() or "unknown"
        dirty = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                                    text=True, timeout=10, cwd=here).stdout.strip())
    except (OSError, subprocess.SubprocessError):
        commit, dirty = "unknown", False
    cpu = platform.processor() or platform.machine()
    try:  # the model name, and its family / model numbers: one name can cover CPU generations whose
        # floating-point kernels differ, and with them the checkpoint a training run gives (docs/history.md)
        with open("/proc/cpuinfo") as f:
            info = dict(line.split(":", 1) for line in f.read().split("\n\n")[0].splitlines() if ":" in line)
        info = {k.strip(): v.strip() for k, v in info.items()}
        cpu = info.get("model name", cpu)
        if "cpu family" in info and "model" in info:
            cpu += f" (family {info['cpu family']}, model {info['model']})"
    except OSError:
        pass
    return {"commit": commit + ("+dirty" if dirty else ""), "machine": f"{cpu}, {os.cpu_count()} cores",
            "python": platform.python_version(), "packages": package_versions(),
            "utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M"),
            **({"seed": seed} if seed is not None else {})}


#: The installed packages whose numerics reach the data or the checkpoint: pyproject.toml pins none
#: exactly, and the same commit on the same CPU gives other demonstrations or weights when one differs.
NUMERIC_PACKAGES = ("mujoco", "numpy", "scipy", "torch", "lerobot", "diffusers", "gymnasium", "opencv-python-headless",
                    "pytorch-kinematics")


def package_versions() -> dict:
    """The installed versions of :data:`NUMERIC_PACKAGES` (None: not installed)."""
    from importlib import metadata

    versions = {}
    for name in NUMERIC_PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


#: What identifies a policy checkpoint: its weights and config (``train_config.json`` holds the
#: training machine's paths, the processors' files the same normalisation for any checkpoint).
CHECKPOINT_CONTENT = ("model.safetensors", "config.json")
#: What identifies a LeRobot dataset: its frames (and a prepared dataset's validation frames). Its
#: metadata holds paths and times, and LeRobot orders ``meta/stats.json``'s keys and the episodes'
#: task lists by Python's per-process string hashing.
DATASET_CONTENT = ("data/*/*.parquet",)


def content_sha256(path, include: tuple[str, ...] | None = None) -> str | None:
    """A SHA-256 of what a dataset or checkpoint holds: its files (those matching a glob of
    ``include``, relative to ``path``; None: all) by relative path and bytes, in sorted order.
    None if ``path`` is missing."""
    import hashlib
    from pathlib import Path

    root = Path(path)
    if not root.exists():
        return None
    if root.is_file():
        files = [root]
    else:
        files = sorted(p for p in root.rglob("*") if p.is_file()
                       and (include is None or any(p.relative_to(root).match(g) for g in include)))
    digest = hashlib.sha256()
    for f in files:
        rel = f.name if f == root else f.relative_to(root).as_posix()
        digest.update(rel.encode() + b"\0")
        with f.open("rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                digest.update(block)
    return digest.hexdigest()
