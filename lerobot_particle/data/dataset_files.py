"""Opening a LeRobot dataset folder the user named, with the error contract (docs/errors.md).

``LeRobotDataset(repo_id, root=...)`` creates a missing ``root``, falls back to the hub when
local files are missing, and raises ``JSONDecodeError``, ``ArrowInvalid``,
``DatasetGenerationError`` or ``TypeError`` on truncated files. :func:`open_lerobot_dataset`
checks the folder first (without the hub) and translates what LeRobot raises while it reads
it into a :class:`ParticleDataError` that names the folder.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import read_json_file, reading
from .errors import ParticleDataError

INFO_FILE = "meta/info.json"
INFO_KEYS = ("codebase_version", "fps", "features", "total_episodes", "total_frames", "data_path")


def _fix(kind: str | None) -> str:
    made_by = {"raw": "`lerobot-particle collect` or `ingest`", "prepared": "`lerobot-particle prepare`"}.get(
        kind or "", "the command that made it")
    return f"; the dataset is incomplete or damaged: write it again with {made_by}"


def check_lerobot_dataset_files(root, kind: str | None = None) -> Path:
    """Raise :class:`ParticleDataError` unless ``root`` is a complete local LeRobot dataset folder.

    ``kind`` (``"raw"`` or ``"prepared"``) also requires and checks that kind's particle
    metadata file. Every parquet file's footer is read, so a truncated file is found here.
    """
    root = Path(root)
    if not root.exists():
        raise ParticleDataError(f"{root}: no such dataset folder")
    if not root.is_dir():
        raise ParticleDataError(f"{root}: a file, not a dataset folder")
    if kind == "raw":
        from .raw_meta import load_raw_meta

        load_raw_meta(root)
    elif kind == "prepared":
        from .prepared import load_particle_meta

        load_particle_meta(root)
    elif kind is not None:
        raise ValueError(f"kind: expected None, 'raw' or 'prepared', got {kind!r}")  # a caller's bug
    fix = _fix(kind)
    info = read_json_file(root / INFO_FILE, "LeRobot dataset info", ParticleDataError,
                          f"; {root} is not a LeRobot dataset folder" if not (root / INFO_FILE).exists() else fix)
    missing = [k for k in INFO_KEYS if not isinstance(info, dict) or k not in info]
    if missing:
        raise ParticleDataError(f"{root / INFO_FILE}: no {missing} field(s){fix}")
    if not isinstance(info["features"], dict) or not info["features"]:
        raise ParticleDataError(f"{root / INFO_FILE}: 'features' is not a mapping of feature names{fix}")
    if (root / "meta" / "stats.json").exists():
        read_json_file(root / "meta" / "stats.json", "LeRobot dataset statistics", ParticleDataError, fix)
    groups = {"meta/tasks.parquet": [root / "meta" / "tasks.parquet"],
              "meta/episodes/*.parquet": sorted((root / "meta" / "episodes").rglob("*.parquet")),
              "data/*.parquet": sorted((root / "data").rglob("*.parquet"))}
    import pyarrow.parquet as pq

    for pattern, files in groups.items():
        files = [f for f in files if f.is_file()]
        if not files:
            raise ParticleDataError(f"{root}: no {pattern} file(s){fix}")
        for f in files:
            with reading(f, "not a readable parquet file (truncated or corrupt?)", ParticleDataError, fix):
                pq.read_metadata(f)
    return root


def has_videos(root) -> bool:
    """Whether the (checked) dataset at ``root`` stores any feature as video."""
    info = read_json_file(Path(root) / INFO_FILE, "LeRobot dataset info", ParticleDataError)
    return any(isinstance(f, dict) and f.get("dtype") == "video" for f in info["features"].values())


def open_lerobot_dataset(repo_id: str, root, kind: str | None = None):
    """``LeRobotDataset(repo_id, root=root)`` of a checked local folder (never the hub), with
    read errors translated into :class:`ParticleDataError`."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = check_lerobot_dataset_files(root, kind)
    # no video features: no video decoder to probe (LeRobot logs torchcodec's whole load failure otherwise)
    backend = None if has_videos(root) else "pyav"
    # KeyError / TypeError: LeRobot's parsing of a metadata file with a missing or mistyped field
    with reading(root, "not a readable LeRobot dataset", ParticleDataError, _fix(kind), also=(KeyError, TypeError)):
        return LeRobotDataset(repo_id, root=root, video_backend=backend)
