"""Fixtures built once per test run, whichever pytest-xdist worker asks first."""

import os
import shutil


def build_once(tmp_path_factory, name: str, build):
    """``<shared tmp>/<name>``, made by ``build(path)`` once for the whole test run: under
    pytest-xdist every worker has its own base temp folder, and a session fixture would be
    built once per worker; this builds it in their common parent, under a file lock, and the
    other workers wait for it. Use it for read-only fixtures that cost seconds (a trained
    checkpoint)."""
    from pathlib import Path

    from filelock import FileLock

    base = tmp_path_factory.getbasetemp()
    shared = Path(base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base)
    path, done = shared / name, shared / f"{name}.done"
    with FileLock(str(shared / f"{name}.lock")):
        if not done.exists():
            shutil.rmtree(path, ignore_errors=True)
            build(path)
            done.touch()
    return path
