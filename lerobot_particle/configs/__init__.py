"""The shipped ``lerobot-train`` presets (``--config_path``), installed with the package.

LeRobot's ``--config_path`` takes a file, a folder or a hub repo id, not a name, so a preset
is used through its installed path, from any directory::

    lerobot-train --config_path=$(python -m lerobot_particle.configs particle_cpu) --dataset.root=...

``python -m lerobot_particle.configs`` alone lists the presets. In a checkout, ``configs/`` is
a link to this folder, so ``--config_path=configs/particle_cpu.json`` works there too.
"""

from __future__ import annotations

import sys
from importlib.resources import files
from pathlib import Path


class ConfigNotFoundError(ValueError):
    """An unknown preset name."""


def available() -> list[str]:
    """Names of the shipped presets (file names without ``.json``)."""
    return sorted(p.name[:-5] for p in files(__name__).iterdir() if p.name.endswith(".json"))


def config_path(name: str) -> Path:
    """The installed JSON file of preset ``name`` (``particle_cpu`` or ``particle_cpu.json``)."""
    stem = name[:-5] if name.endswith(".json") else name
    if stem not in available():
        raise ConfigNotFoundError(f"config {name!r}: no such preset; the shipped presets are {available()}")
    return Path(str(files(__name__).joinpath(f"{stem}.json")))


def main(argv: list[str] | None = None) -> int:
    """Print a preset's path (for ``--config_path=$(...)``), or list the presets."""
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help", "--list"):
        for name in available():
            print(f"{name}\t{config_path(name)}")
        return 0
    try:
        print(config_path(argv[0]))
    except ConfigNotFoundError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0
