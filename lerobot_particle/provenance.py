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
        # floating-point kernels differ (the main job's checkpoint is reproducible per generation)
        with open("/proc/cpuinfo") as f:
            info = dict(line.split(":", 1) for line in f.read().split("\n\n")[0].splitlines() if ":" in line)
        info = {k.strip(): v.strip() for k, v in info.items()}
        cpu = info.get("model name", cpu)
        if "cpu family" in info and "model" in info:
            cpu += f" (family {info['cpu family']}, model {info['model']})"
    except OSError:
        pass
    return {"commit": commit + ("+dirty" if dirty else ""), "machine": f"{cpu}, {os.cpu_count()} cores",
            "python": platform.python_version(), "utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M"),
            **({"seed": seed} if seed is not None else {})}
