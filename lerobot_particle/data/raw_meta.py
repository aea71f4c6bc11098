"""The raw particle-track dataset's own metadata file, ``meta/particle_raw.json`` (raw.py)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..errors import read_json_file
from .camera import CameraModel
from .errors import ParticleDataError

RAW_META_FILE = "meta/particle_raw.json"
RAW_FORMAT_VERSION = 1


@dataclass
class RawMeta:
    objects: list[str]
    frame: str
    camera: CameraModel | None
    source: dict
    fps: int
    format_version: int = RAW_FORMAT_VERSION
    invalid: dict | None = None  # per phase and object: invalid readings and tracks (quality.reading_counts)

    def to_json(self) -> dict:
        out = {"format_version": self.format_version, "objects": self.objects, "frame": self.frame,
               "camera": self.camera.to_dict() if self.camera else None, "source": self.source, "fps": self.fps}
        if self.invalid is not None:
            out["invalid"] = self.invalid
        return out

    @classmethod
    def from_json(cls, d: dict, where: str) -> RawMeta:
        try:
            return cls(objects=list(d["objects"]), frame=str(d["frame"]),
                       camera=CameraModel.from_dict(d["camera"], where) if d.get("camera") else None,
                       source=dict(d.get("source", {})), fps=int(d["fps"]),
                       format_version=int(d.get("format_version", RAW_FORMAT_VERSION)),
                       invalid=dict(d["invalid"]) if d.get("invalid") is not None else None)
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            if isinstance(exc, ParticleDataError):
                raise
            raise ParticleDataError(f"{where}: malformed raw particle metadata ({exc!r})") from None


def load_raw_meta(root) -> RawMeta:
    path = Path(root) / RAW_META_FILE
    if not path.is_file():
        raise ParticleDataError(f"{path}: not found; {root} is not a raw particle-track dataset "
                                "(make one with `lerobot-particle collect` or `lerobot-particle ingest`)")
    return RawMeta.from_json(read_json_file(path, "raw particle metadata", ParticleDataError,
                                            "; write the dataset again with `lerobot-particle collect` or `ingest`"), str(path))
