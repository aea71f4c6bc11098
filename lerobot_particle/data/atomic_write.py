"""Atomic writes of dataset folders: build ``<root>.partial``, then swap it in, so a failed or
killed write never leaves a half-written dataset and never destroys the old one."""

from __future__ import annotations

import contextlib
import shutil
from pathlib import Path

from .errors import ParticleDataError


def begin_write(root, overwrite: bool) -> tuple[Path, Path]:
    """(root, partial) for an atomic dataset write: refuse an existing ``root`` unless
    ``overwrite``, and clear a ``<root>.partial`` left by an earlier crash."""
    root = Path(root)
    if root.exists() and not overwrite:
        raise ParticleDataError(f"{root}: already exists; choose another output or pass --overwrite")
    partial = root.with_name(root.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    return root, partial


def finish_write(partial: Path, root: Path) -> None:
    """Replace ``root`` by the complete ``partial`` (the old dataset survives any failure before this)."""
    if root.exists():
        shutil.rmtree(root)
    partial.rename(root)


def discard_partial(ds, partial: Path) -> None:
    """Close a half-written LeRobotDataset (its parquet writer still holds files) and delete it."""
    if ds is not None:
        with contextlib.suppress(Exception):  # the dataset is being thrown away
            ds.finalize()
    shutil.rmtree(partial, ignore_errors=True)
