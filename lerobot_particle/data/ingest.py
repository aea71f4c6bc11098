"""``lerobot-particle ingest``: real tracker output -> a raw particle-track dataset (thesis 4.2.1).

Everything the command is given is checked before anything is written
(docs/data.md, "Ingestion checks"):

- the camera file: ``T_world_cam``, ``width``, ``height``, and ``K`` / ``dist`` unless the
  tracker files carry them; what the tracker files carry must agree with it
  (:func:`~lerobot_particle.data.trackers.check_calibration`); ``T_world_cam`` must map into
  a z-up world (:func:`~lerobot_particle.data.camera.check_z_up_world`);
- each object's tracks: metres (not millimetres), pixels of the camera's image, at least
  one track and one valid reading;
- the phases (``phases.json`` / ``phases.csv``, or found from the moving object's motion):
  every phase at least :data:`~lerobot_particle.data.phases.MIN_PHASE_FRAMES` frames, the
  length preparation needs;
- the output: never one of the inputs, ``--overwrite`` replaces a dataset only.

The invalid readings and tracks per phase and object go into the raw metadata
(``invalid``) and are printed.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from ..errors import ParticleUsageError, check_output_path, check_repo_id, read_json_file
from .atomic_write import check_output
from .camera import CameraModel, check_z_up_world
from .errors import ParticleDataError
from .phases import check_phase_lengths, load_phase_file, segment_phases
from .raw import RawEpisode, load_raw_meta, write_raw_dataset
from .trackers import load_spatialtracker_uvd, load_tapip3d_npz, tracker_calibration

FORMATS = ("spatialtracker", "tapip3d")
OBJECT_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_-]*$")
CAMERA_FIELDS = ("K", "dist", "T_world_cam", "width", "height")


@dataclass
class IngestReport:
    demonstrations: int
    frames: int
    invalid: dict  # {phase: {object: counts}} (quality.reading_counts, summed)


def check_objects(objects, moving: str, names: str = "<object>.npz in every demonstration folder") -> list[str]:
    """``objects`` as a list, checked: valid distinct names (each names ``names``), ``moving`` among them."""
    objects = list(objects)
    if not objects:
        raise ParticleUsageError("--objects: give at least one object name, e.g. --objects bottle cup")
    bad = [o for o in objects if not OBJECT_NAME.match(str(o))]
    if bad:
        raise ParticleUsageError(f"--objects {bad}: object names are letters, digits, '_' and '-', starting with a letter "
                                 f"(each names {names})")
    if len(set(objects)) != len(objects):
        raise ParticleUsageError(f"--objects {objects}: an object is named twice")
    if moving not in objects:
        raise ParticleUsageError(f"--moving {moving!r}: not among --objects {objects}; the moving object's motion "
                                 "segments the phases, so it must be one of them")
    return objects


def check_input_folders(folders, what: str = "demonstration", holding: str = "<object>.npz files") -> list[Path]:
    """The input folders, one per ``what``: each exists, is a folder and is given once."""
    dirs = [Path(d) for d in folders]
    if not dirs:
        raise ParticleUsageError(f"give at least one {what} folder")
    for d in dirs:
        if not d.exists():
            raise ParticleDataError(f"{d}: no such {what} folder")
        if not d.is_dir():
            raise ParticleDataError(f"{d}: not a folder; give one folder per {what}, holding {holding}")
    resolved = [d.resolve() for d in dirs]
    twice = sorted({str(d) for d, r in zip(dirs, resolved) if resolved.count(r) > 1})
    if twice:
        raise ParticleUsageError(f"{what} folder(s) {twice} given twice; each {what} once")
    return dirs


def _check_arguments(demos, output, camera_file, fmt: str, objects, moving: str, fps: int, repo_id: str,
                     overwrite: bool) -> list[Path]:
    if fmt not in FORMATS:
        raise ParticleUsageError(f"--format {fmt!r}: expected one of {list(FORMATS)}")
    check_objects(objects, moving)
    if isinstance(fps, bool) or not isinstance(fps, int) or fps < 1:
        raise ParticleUsageError(f"--fps {fps!r}: expected the video's frame rate, an integer >= 1")
    check_repo_id(repo_id)
    dirs = check_input_folders(demos)
    inputs = {f"demonstration folder {i}": d for i, d in enumerate(dirs)}
    inputs["camera file"] = camera_file
    check_output_path(output, inputs=inputs)
    check_output(output, overwrite)
    return dirs


def load_ingest_camera(camera_file, calibration: dict, fmt: str) -> CameraModel:
    """The camera of ``camera_file`` (JSON), with ``K`` / ``dist`` taken from the tracker's
    ``calibration`` where the file leaves them out; checked for a z-up world frame."""
    d = read_json_file(camera_file, "camera file", ParticleDataError,
                       "; give a JSON file with K, dist, T_world_cam, width, height (docs/data.md)")
    if not isinstance(d, dict):
        raise ParticleDataError(f"{camera_file}: expected a JSON object with {list(CAMERA_FIELDS)}, got a {type(d).__name__}")
    unknown = sorted(set(d) - set(CAMERA_FIELDS))
    if unknown:
        raise ParticleDataError(f"{camera_file}: unknown camera field(s) {unknown}; expected {list(CAMERA_FIELDS)}")
    d = dict(d)
    if "K" not in d:
        if "K" not in calibration:
            raise ParticleDataError(f"{camera_file}: no intrinsics K, and the tracker files carry none; give K (3 x 3)")
        d["K"] = calibration["K"].tolist()
    if "dist" not in d:
        if "dist" in calibration:
            d["dist"] = calibration["dist"].tolist()
        elif fmt == "spatialtracker":
            raise ParticleDataError(f"{camera_file}: no distortion 'dist', and the tracker files carry none; pixels are "
                                    "lifted through it, so give it (OpenCV k1, k2, p1, p2[, k3]; [] for a camera "
                                    "without distortion)")
    camera = CameraModel.from_dict(d, str(camera_file))
    check_z_up_world(camera, str(camera_file))
    return camera


def ingest_demonstrations(demos, output, *, camera_file, fmt: str, objects=("bottle", "cup"), moving: str = "bottle",
                          fps: int = 30, repo_id: str = "local/pour_tracked_raw", overwrite: bool = False):
    """Read one folder per demonstration (``<object>.npz`` each, optional ``phases.json`` /
    ``phases.csv``) into a raw particle-track dataset at ``output``; returns ``(dataset, report)``."""
    dirs = _check_arguments(demos, output, camera_file, fmt, objects, moving, fps, repo_id, overwrite)
    objects = list(objects)
    first = dirs[0] / f"{objects[0]}.npz"
    camera = load_ingest_camera(camera_file, tracker_calibration(first), fmt)
    episodes, n_by_object = [], {}
    for demo_dir in dirs:
        tracks, valid = {}, {}
        for obj in objects:
            path = demo_dir / f"{obj}.npz"
            if fmt == "spatialtracker":
                tracks[obj], valid[obj] = load_spatialtracker_uvd(path, camera)
            else:
                out = load_tapip3d_npz(path, camera=camera)
                tracks[obj], valid[obj] = out["points"], out["valid"]
            n = n_by_object.setdefault(obj, tracks[obj].shape[1])
            if tracks[obj].shape[1] != n:
                raise ParticleDataError(f"{path}: {tracks[obj].shape[1]} tracks, but {n} in the first demonstration; "
                                        "every demonstration needs the same number of tracks per object")
            if n < 3:
                raise ParticleDataError(f"{path}: only {n} track(s); an object needs at least 3")
        lengths = {o: t.shape[0] for o, t in tracks.items()}
        if len(set(lengths.values())) != 1:
            raise ParticleDataError(f"{demo_dir}: objects have different numbers of frames {lengths}; track them over the same video")
        T = next(iter(lengths.values()))
        phase_file = next((p for p in (demo_dir / "phases.json", demo_dir / "phases.csv") if p.is_file()), None)
        if phase_file is not None:
            phases = load_phase_file(phase_file, T)
            check_phase_lengths(phases, str(phase_file), "the file's")
        else:
            seg = segment_phases(tracks[moving], valid[moving])
            phases = seg.labels()
            check_phase_lengths(phases, f"{demo_dir}", "automatic")
        episodes.append(RawEpisode(tracks=tracks, valid=valid, phases=phases,
                                   info={"source": str(demo_dir), "phases": str(phase_file) if phase_file else "automatic"}))
    source = {"kind": "tracker", "tracker": fmt, "inputs": [str(d) for d in dirs], "camera_file": str(camera_file),
              "moving": moving,
              "phases": {str(d): ep.info["phases"] for d, ep in zip(dirs, episodes)}}
    ds = write_raw_dataset(episodes, output, repo_id, objects=n_by_object, camera=camera, source=source, fps=fps,
                           overwrite=overwrite)
    meta = load_raw_meta(output)
    return ds, IngestReport(demonstrations=len(episodes), frames=int(sum(ep.num_frames for ep in episodes)),
                            invalid=meta.invalid or {})
