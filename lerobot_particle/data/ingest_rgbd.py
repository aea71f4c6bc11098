"""``lerobot-particle ingest-rgbd``: RGB-D recordings -> tracked particles -> a raw dataset.

Each recording is a folder in the TUM RGB-D layout (:mod:`~lerobot_particle.data.rgbd_recording`).
Every recording is checked completely before the first is tracked, and the dataset is
written atomically, so a bad recording leaves nothing behind. Then, per recording: the
first frame's masks (``masks/<object>.png``, or YOLO-World + SAM with ``masks="sam"``) seed
the particles, :func:`~lerobot_particle.data.pixel_tracker.track_rgbd` follows them through
the colour and depth frames, and the phases come from ``phases.json`` / ``phases.csv`` or
from the moving object's motion (:func:`~lerobot_particle.data.phases.segment_phases`), as
in ``ingest``.
"""

from __future__ import annotations

import importlib.util
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ParticleUsageError, check_output_path, check_repo_id
from .atomic_write import check_output
from .camera import same_distortion, same_intrinsics
from .errors import ParticleDataError
from .ingest import IngestReport, check_input_folders, check_objects
from .phases import check_phase_lengths, segment_phases
from .pixel_tracker import PixelTrackerConfig, track_rgbd
from .raw import RawEpisode, load_raw_meta, write_raw_dataset
from .rgbd_recording import LAYOUT, MAX_DIFFERENCE_S, TUM_DEPTH_SCALE, RgbdRecording, open_rgbd_recording

DEFAULT_PARTICLES = {"bottle": 160, "cup": 120}
MASK_SOURCES = ("png", "sam")
#: where ``--masks sam`` looks for its weights unless --yolo-weights / --sam-weights say otherwise
WEIGHTS_DIR = Path("~/.cache/lerobot_particle/perception")
YOLO_WEIGHTS, SAM_WEIGHTS = "yolov8s-worldv2.pt", "sam_b.pt"
HOLDING = "rgb.txt, depth.txt, rgb/, depth/, camera.json and masks/ (TUM RGB-D layout, docs/data.md)"


@dataclass
class RgbdIngestReport(IngestReport):
    #: per recording: frames, tracker seconds, share of valid readings per object
    tracking: dict = field(default_factory=dict)


def particle_counts(objects: list[str], particles) -> dict[str, int]:
    """{object: particles}: from one count for every object, a count per object (a dict, or a
    sequence in ``objects``' order), or None (:data:`DEFAULT_PARTICLES`)."""
    def whole(v) -> bool:
        return isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= 3

    if particles is None:
        missing = [o for o in objects if o not in DEFAULT_PARTICLES]
        if missing:
            raise ParticleUsageError(f"--particles: no default count for {missing} (defaults: {DEFAULT_PARTICLES}); "
                                     "give --particles N (every object) or one N per object")
        return {o: DEFAULT_PARTICLES[o] for o in objects}
    if isinstance(particles, dict):
        counts = dict(particles)
    elif whole(particles):
        counts = {o: int(particles) for o in objects}
    else:
        values = list(particles)
        if len(values) == 1:
            values *= len(objects)
        if len(values) != len(objects):
            raise ParticleUsageError(f"--particles {values}: give one count for every object, or one per object of "
                                     f"--objects {objects}")
        counts = dict(zip(objects, values))
    if set(counts) != set(objects) or not all(whole(n) for n in counts.values()):
        raise ParticleUsageError(f"--particles {counts}: expected a count >= 3 for each of {objects}")
    return {o: int(counts[o]) for o in objects}


def sam_segmenter(objects: list[str], yolo_weights=None, sam_weights=None):
    """YOLO-World + SAM (:class:`~lerobot_particle.data.perception.YoloWorldSamSegmenter`) for the
    first frames, each object's name its prompt; needs the ``perception`` extra and local weights."""
    yolo = Path(yolo_weights or WEIGHTS_DIR / YOLO_WEIGHTS).expanduser()
    sam = Path(sam_weights or WEIGHTS_DIR / SAM_WEIGHTS).expanduser()
    where = (f"the weights go at {yolo} and {sam} (or pass --yolo-weights / --sam-weights), this command downloads none; "
             "or give masks/<object>.png and --masks png")
    if importlib.util.find_spec("ultralytics") is None:
        raise ParticleDataError("--masks sam needs the optional perception extra (ultralytics): pip install "
                                f"'lerobot-policy-particle[perception]'; {where}")
    for flag, path in (("--yolo-weights", yolo), ("--sam-weights", sam)):
        if not path.is_file():
            raise ParticleDataError(f"--masks sam: {flag} {path} not found; {where}")
    from .perception import YoloWorldSamSegmenter

    return YoloWorldSamSegmenter({o: o.replace("_", " ") for o in objects}, yolo, sam)


def _tracker_config(config) -> PixelTrackerConfig:
    if config is None or isinstance(config, PixelTrackerConfig):
        return config or PixelTrackerConfig()
    if isinstance(config, dict):
        unknown = sorted(set(config) - set(PixelTrackerConfig().to_dict()))
        if unknown:
            raise ParticleUsageError(f"tracker_config: unknown field(s) {unknown}; known: "
                                     f"{sorted(PixelTrackerConfig().to_dict())}")
        return PixelTrackerConfig(**config)
    raise ParticleUsageError(f"tracker_config: expected a PixelTrackerConfig or a dict, got {type(config).__name__}")


def _check_same_camera(recordings: list[RgbdRecording]) -> None:
    first = recordings[0]
    for rec in recordings[1:]:
        a, b = first.camera, rec.camera
        if (a.width, a.height) != (b.width, b.height) or not same_intrinsics(a.K, b.K) or not same_distortion(a.dist, b.dist):
            raise ParticleDataError(f"{rec.folder / 'camera.json'}: another camera than {first.folder / 'camera.json'} "
                                    "(size, K or dist differ); a dataset holds the recordings of one camera, so "
                                    "ingest the others into a dataset of their own")


def _fps(recordings: list[RgbdRecording], fps) -> tuple[int, str]:
    if fps is not None:
        if isinstance(fps, bool) or not isinstance(fps, (int, np.integer)) or fps < 1:
            raise ParticleUsageError(f"--fps {fps!r}: expected the recording's frame rate, an integer >= 1")
        return int(fps), "--fps"
    rates = {str(rec.folder): rec.fps() for rec in recordings}
    if len(set(rates.values())) > 1:
        raise ParticleDataError(f"the recordings' timestamps give different frame rates {rates}; a dataset has one, "
                                "so pass --fps or ingest them separately")
    return next(iter(rates.values())), "timestamps"


def ingest_rgbd(recordings, output, *, objects=("bottle", "cup"), particles=None, moving: str = "bottle",
                depth_scale: float = TUM_DEPTH_SCALE, masks: str = "png", fps: int | None = None,
                repo_id: str = "local/pour_rgbd_raw", overwrite: bool = False, tracker_config=None, seed: int = 0,
                yolo_weights=None, sam_weights=None):
    """Track RGB-D recordings (TUM RGB-D layout) into a raw particle-track dataset at ``output``.

    ``particles``: one count for every object, or one per object (a dict or a list in
    ``objects``' order); None: :data:`DEFAULT_PARTICLES`. ``fps``: None reads it from the
    timestamps. Returns ``(dataset, report)`` (an :class:`RgbdIngestReport`)."""
    objects = check_objects(objects, moving, "masks/<object>.png in every recording folder")
    counts = particle_counts(objects, particles)
    if masks not in MASK_SOURCES:
        raise ParticleUsageError(f"--masks {masks!r}: expected one of {list(MASK_SOURCES)}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParticleUsageError(f"--seed {seed!r}: expected an integer >= 0")
    config = _tracker_config(tracker_config)
    check_repo_id(repo_id)
    dirs = check_input_folders(recordings, "recording", HOLDING)
    check_output_path(output, inputs={f"recording folder {i}": d for i, d in enumerate(dirs)})
    check_output(output, overwrite)
    segmenter = sam_segmenter(objects, yolo_weights, sam_weights) if masks == "sam" else None
    recs = [open_rgbd_recording(d, objects=objects, depth_scale=depth_scale, masks=masks) for d in dirs]
    _check_same_camera(recs)
    rate, rate_from = _fps(recs, fps)

    episodes, tracking = [], {}
    for rec in recs:
        first = rec.masks if rec.masks is not None else segmenter.segment(rec.read_rgb(0))
        t0 = time.perf_counter()
        tracks, valid, _ = track_rgbd(rec.frames(), first, counts, rec.camera, config, seed=seed)
        seconds = time.perf_counter() - t0
        for name in objects:
            seeded = int(valid[name][0].sum())
            if seeded < 3:
                raise ParticleDataError(f"{rec.folder}: only {seeded} of the {counts[name]} particles of {name!r} have a "
                                        "depth reading in the first frame; the mask must cover the object where the "
                                        "depth frame (registered to the colour camera) reads it")
        phases = rec.phases()
        if phases is None:
            try:
                phases = segment_phases(tracks[moving], valid[moving]).labels()
            except ParticleDataError as exc:
                raise ParticleDataError(f"{rec.folder}: no phases.json, and the phases could not be found from the "
                                        f"{moving}'s tracked motion ({exc}); give a phases.json "
                                        '({"pick": [0, a], "pour": [a, b], "place": [b, T]})') from None
            check_phase_lengths(phases, str(rec.folder), "automatic")
        phase_source = str(rec.phase_file) if rec.phase_file else "automatic"
        episodes.append(RawEpisode(tracks=tracks, valid=valid, phases=phases,
                                   info={"source": str(rec.folder), "phases": phase_source}))
        tracking[str(rec.folder)] = {"frames": rec.num_frames, "tracker_s": round(seconds, 3),
                                     "valid_share": {o: float(valid[o].mean()) for o in objects}}
    source = {"kind": "rgbd recording", "layout": LAYOUT, "tracker": "PixelTracker", "pixel_tracker": config.to_dict(),
              "depth_scale": float(depth_scale), "association_max_difference_s": MAX_DIFFERENCE_S,
              "masks": "masks/<object>.png" if masks == "png" else "YOLO-World + SAM", "particles": counts,
              "moving": moving, "seed": int(seed), "fps_from": rate_from, "inputs": [str(d) for d in dirs],
              "phases": {str(d): ep.info["phases"] for d, ep in zip(dirs, episodes)}, "tracking": tracking}
    if any(not np.allclose(r.camera.T_world_cam, recs[0].camera.T_world_cam) for r in recs):
        source["cameras"] = {str(r.folder): r.camera.to_dict() for r in recs}  # one camera, moved between recordings
    ds = write_raw_dataset(episodes, output, repo_id, objects=counts, camera=recs[0].camera, source=source, fps=rate,
                           overwrite=overwrite)
    report = RgbdIngestReport(demonstrations=len(episodes), frames=int(sum(ep.num_frames for ep in episodes)),
                              invalid=load_raw_meta(output).invalid or {}, tracking=tracking)
    return ds, report


def tracking_lines(tracking: dict) -> list[str]:
    """What ``ingest-rgbd`` prints per recording: frames, valid readings per object, tracker time."""
    out = []
    for folder, t in tracking.items():
        shares = ", ".join(f"{o} {100 * s:.1f} %" for o, s in t["valid_share"].items())
        out.append(f"  {folder}: {t['frames']} frames, valid readings {shares}; tracked in {t['tracker_s']:.1f} s "
                   f"({t['frames'] / max(t['tracker_s'], 1e-3):.0f} frames/s)")
    return out
