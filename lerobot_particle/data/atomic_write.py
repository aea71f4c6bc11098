"""Atomic writes of dataset folders: build ``<root>.partial``, then swap it in, so a failed or
killed write never leaves a half-written dataset and never destroys the old one."""

from __future__ import annotations

import contextlib
import shutil
from pathlib import Path

from .errors import ParticleDataError


def check_output(root, overwrite: bool) -> Path:
    """Raise :class:`ParticleDataError` unless a dataset may be written at ``root``: it does not
    exist, or ``overwrite`` is given and it is an empty folder or a LeRobot dataset (never a
    file, never a folder of something else: ``--overwrite`` replaces datasets only), nor the
    working folder or a folder above it."""
    given = root
    root = Path(root).expanduser().resolve()
    here = Path.cwd().resolve()
    if root == here or root in here.parents:
        what = "the working folder" if root == here else "a folder above the working folder"
        raise ParticleDataError(f"{given}: {what}; a dataset is written into a folder of its own, so name a new one "
                                f"(e.g. {Path(given) / 'dataset'})")
    if root.exists() or root.is_symlink():
        if not root.is_dir():
            raise ParticleDataError(f"{root}: exists and is not a folder; choose another output")
        if not overwrite:
            raise ParticleDataError(f"{root}: already exists; choose another output or pass --overwrite")
        if any(root.iterdir()) and not (root / "meta" / "info.json").is_file():
            raise ParticleDataError(f"{root}: exists and is not a LeRobot dataset; --overwrite only replaces a dataset, "
                                    "so choose another output (nothing was deleted)")
    partial = root.with_name(root.name + ".partial")
    if partial.exists() and not partial.is_dir():
        raise ParticleDataError(f"{partial}: a file is in the way of the temporary dataset folder; remove it")
    return root


def begin_write(root, overwrite: bool) -> tuple[Path, Path]:
    """(root, partial) for an atomic dataset write: refuse what :func:`check_output` refuses,
    and clear a ``<root>.partial`` left by an earlier crash."""
    root = check_output(root, overwrite)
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
