"""An RGB-D recording folder in the TUM RGB-D layout: what ``lerobot-particle ingest-rgbd`` reads.

::

    <recording>/
      rgb/<timestamp>.png     colour frames, 8-bit
      depth/<timestamp>.png   depth frames, 16-bit single channel, ``depth_scale`` units per metre
                              (TUM: 5000; RealSense / Azure Kinect exports: 1000 = millimetres);
                              0 = no reading; registered to the colour camera (same pixels)
      rgb.txt, depth.txt      TUM's frame lists: "timestamp filename" lines, '#' comments
      camera.json             K, dist, T_world_cam, width, height (the file ``ingest --camera`` reads)
      masks/<object>.png      the first colour frame's object masks, non-zero = the object
      phases.json             optional, as for ``ingest`` (or phases.csv)

Colour and depth frames are paired by TUM's ``associate.py`` rule: every pair of timestamps
less than :data:`MAX_DIFFERENCE_S` (0.02 s) apart is a candidate, the closest candidates are
taken first and each frame is used once. Every colour frame must find its depth frame.

:func:`open_rgbd_recording` checks a folder completely before any frame is tracked (each
failure is one :class:`ParticleDataError` line naming the file and the fix);
:func:`write_tum_rgbd` writes one (tests, simulation exports).
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import read_json_file, reading
from .camera import CameraModel, check_z_up_world
from .errors import ParticleDataError
from .phases import check_phase_lengths, load_phase_file
from .prepared import ACTIONS

LAYOUT = "TUM RGB-D"
TUM_DEPTH_SCALE = 5000.0
MILLIMETRE_DEPTH_SCALE = 1000.0  # RealSense and Azure Kinect exports
#: TUM associate.py's default: colour and depth timestamps further apart are not one frame
MAX_DIFFERENCE_S = 0.02
#: the median depth (metres) of a plausible recording's first frame
DEPTH_RANGE_M = (0.1, 20.0)
CAMERA_FILE = "camera.json"
CAMERA_FIELDS = ("K", "dist", "T_world_cam", "width", "height")
MASKS_DIR = "masks"
PHASE_FILES = ("phases.json", "phases.csv")
_PNG = b"\x89PNG\r\n\x1a\n"
_COLOUR_TYPES = {0: "grey", 2: "RGB", 3: "palette", 4: "grey + alpha", 6: "RGBA"}


@dataclass
class RgbdRecording:
    """A checked recording: the associated frame files in time order, the camera, the masks."""

    folder: Path
    rgb_files: list[Path]
    depth_files: list[Path]
    timestamps: np.ndarray  # (T,) colour timestamps, seconds
    camera: CameraModel
    depth_scale: float
    masks: dict[str, np.ndarray] | None  # {object: (H, W) bool}; None: found by a segmenter
    phase_file: Path | None

    @property
    def num_frames(self) -> int:
        return len(self.rgb_files)

    def fps(self) -> int:
        """The frame rate of the timestamps (1 / the median frame interval), rounded."""
        return max(1, int(round(1.0 / float(np.median(np.diff(self.timestamps))))))

    def phases(self) -> list[str] | None:
        """Per-frame phase labels from the phase file, or None (found from the motion instead)."""
        return None if self.phase_file is None else load_phase_file(self.phase_file, self.num_frames)

    def read_rgb(self, k: int) -> np.ndarray:
        return _read_rgb(self.rgb_files[k])

    def frames(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """(rgb (H, W, 3) uint8, depth (H, W) float32 metres, 0 = no reading) per frame, read lazily."""
        for rgb, depth in zip(self.rgb_files, self.depth_files):
            yield _read_rgb(rgb), _read_depth(depth).astype(np.float32) / np.float32(self.depth_scale)


# ----------------------------------------------------------------------------- reading

def _read_rgb(path: Path) -> np.ndarray:
    import cv2

    with reading(path, "not a readable colour image", ParticleDataError):
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ParticleDataError(f"{path}: not a readable colour image; colour frames are 8-bit PNGs")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def _read_depth(path: Path) -> np.ndarray:
    import cv2

    with reading(path, "not a readable depth image", ParticleDataError):
        raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None or raw.dtype != np.uint16 or raw.ndim != 2:
        what = "not a readable image" if raw is None else f"a {raw.dtype} image of shape {raw.shape}"
        raise ParticleDataError(f"{path}: {what}; depth frames are 16-bit single-channel PNGs")
    return raw


def png_header(path: Path) -> tuple[int, int, int, int] | None:
    """(width, height, bit depth, colour type) from a PNG's header; None for another file."""
    with reading(path, "not a readable image file", ParticleDataError), open(path, "rb") as f:
        head = f.read(26)
    if len(head) < 26 or head[:8] != _PNG or head[12:16] != b"IHDR":
        return None
    width, height = struct.unpack(">II", head[16:24])
    return width, height, head[24], head[25]


def read_tum_list(path: Path) -> list[tuple[float, str]]:
    """The (timestamp, filename) lines of a TUM frame list (``rgb.txt`` / ``depth.txt``)."""
    fix = ("a TUM RGB-D recording lists its frames in rgb.txt and depth.txt, one 'timestamp filename' line per "
           "frame, e.g. '1305031102.175304 rgb/1305031102.175304.png' ('#' starts a comment)")
    if not path.is_file():
        raise ParticleDataError(f"{path}: not found; {fix}")
    with reading(path, "not a readable frame list", ParticleDataError):
        text = path.read_text()
    entries = []
    for n, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.replace(",", " ").split()
        try:
            t = float(parts[0])
        except ValueError:
            t = math.nan
        if len(parts) < 2 or not math.isfinite(t):
            raise ParticleDataError(f"{path}:{n}: {line[:60]!r} is not a 'timestamp filename' line; {fix}")
        entries.append((t, parts[1]))
    if not entries:
        raise ParticleDataError(f"{path}: lists no frames; {fix}")
    times = [t for t, _ in entries]
    if len(set(times)) != len(times):
        raise ParticleDataError(f"{path}: timestamp {next(t for t in times if times.count(t) > 1)!r} is listed twice; "
                                "each frame once")
    return entries


def associate(first, second, max_difference: float = MAX_DIFFERENCE_S) -> list[tuple[int, int]]:
    """TUM associate.py's pairing of two timestamp lists: every pair closer than ``max_difference``
    (seconds) is a candidate, the closest are taken first, each index once. (i, j) index pairs
    sorted by ``first``."""
    a, b = np.asarray(first, float), np.asarray(second, float)
    order = np.argsort(b)
    sb = b[order]
    candidates = []
    for i, t in enumerate(a):
        lo, hi = np.searchsorted(sb, [t - max_difference, t + max_difference])
        candidates += [(abs(t - sb[k]), i, int(order[k])) for k in range(lo, hi) if abs(t - sb[k]) < max_difference]
    candidates.sort()
    used_a, used_b, pairs = set(), set(), []
    for _, i, j in candidates:
        if i not in used_a and j not in used_b:
            used_a.add(i)
            used_b.add(j)
            pairs.append((i, j))
    return sorted(pairs)


def load_recording_camera(path: Path) -> CameraModel:
    """The recording's ``camera.json``: every field present and known, a z-up world frame."""
    fix = f"; give a JSON file with {list(CAMERA_FIELDS)} (docs/data.md)"
    d = read_json_file(path, "camera file", ParticleDataError, fix)
    if not isinstance(d, dict):
        raise ParticleDataError(f"{path}: expected a JSON object with {list(CAMERA_FIELDS)}, got a {type(d).__name__}")
    unknown, missing = sorted(set(d) - set(CAMERA_FIELDS)), [f for f in CAMERA_FIELDS if f not in d]
    if unknown or missing:
        what = f"unknown camera field(s) {unknown}" if unknown else f"no {missing}"
        raise ParticleDataError(f"{path}: {what}; expected {list(CAMERA_FIELDS)} (dist: OpenCV k1, k2, p1, p2[, k3]; "
                                "[] for a camera without distortion)")
    camera = CameraModel.from_dict(d, str(path))
    check_z_up_world(camera, str(path))
    cx, cy = camera.K[0, 2], camera.K[1, 2]
    if not (0 < cx < camera.width and 0 < cy < camera.height):
        raise ParticleDataError(f"{path}: principal point ({cx:g}, {cy:g}) lies outside the {camera.width} x "
                                f"{camera.height} image; K belongs to another resolution (scale it with the image) "
                                "or is transposed")
    return camera


def _frame_files(folder: Path, listing: str, kind: str) -> list[tuple[float, Path]]:
    entries = read_tum_list(folder / listing)
    files = [(t, folder / name) for t, name in entries]
    missing = [p for _, p in files if not p.is_file()]
    if missing:
        raise ParticleDataError(f"{folder}: {len(missing)} of the {len(files)} {kind} frames listed in {listing} are "
                                f"missing (first: {missing[0].relative_to(folder)}); export every {kind} frame, or "
                                f"list only those that exist")
    return files


def _check_png(path: Path, camera: CameraModel, kind: str, depth_scale: float) -> None:
    header = png_header(path)
    if header is None:
        if kind == "depth":
            raise ParticleDataError(f"{path}: not a PNG; depth frames are 16-bit PNGs ({depth_scale:g} per metre)")
        return  # a colour frame of another format: checked when it is read
    width, height, bits, colour = header
    if kind == "depth" and (bits != 16 or colour != 0):
        raise ParticleDataError(f"{path}: {bits}-bit {_COLOUR_TYPES.get(colour, '?')} PNG; depth frames are 16-bit "
                                f"single-channel PNGs ({depth_scale:g} units per metre): export the raw depth (an 8-bit "
                                "or colour-mapped depth image has lost its range)")
    if kind == "colour" and (bits != 8 or colour not in (2, 6)):
        raise ParticleDataError(f"{path}: {bits}-bit {_COLOUR_TYPES.get(colour, '?')} PNG; colour frames are 8-bit "
                                "RGB PNGs")
    if (width, height) != (camera.width, camera.height):
        raise ParticleDataError(f"{path}: {width} x {height} pixels, but {CAMERA_FILE} says {camera.width} x "
                                f"{camera.height}; the intrinsics must be those of the frames' resolution (scale K "
                                "with the image, or export the frames at the calibrated size)")


def _check_depth_units(path: Path, depth_scale: float) -> None:
    raw = _read_depth(path)
    readings = raw[raw > 0]
    if readings.size == 0:
        raise ParticleDataError(f"{path}: no depth reading (every pixel 0); is the depth stream exported?")
    median = float(np.median(readings))
    lo, hi = DEPTH_RANGE_M
    if not lo <= median / depth_scale <= hi:
        plausible = [s for s in (TUM_DEPTH_SCALE, MILLIMETRE_DEPTH_SCALE) if lo <= median / s <= hi]
        best = min(plausible, key=lambda s: abs(math.log(median / s)), default=None)
        hint = (f"likely --depth-scale {best:g} ({median / best:.2f} m; TUM: 5000, RealSense / Azure Kinect "
                "exports: 1000 = millimetres)" if best else "check the depth export's units")
        raise ParticleDataError(f"{path}: median depth {median:g} units = {median / depth_scale:.3g} m at --depth-scale "
                                f"{depth_scale:g}, outside {lo:g}..{hi:g} m; {hint}")


def _load_mask(path: Path, name: str, camera: CameraModel) -> np.ndarray:
    import cv2

    fix = f"give masks/{name}.png, the first colour frame's mask of the {name} (non-zero = the object)"
    if not path.is_file():
        raise ParticleDataError(f"{path}: no mask for object {name!r}; {fix}")
    with reading(path, "not a readable image", ParticleDataError):
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ParticleDataError(f"{path}: not a readable image; {fix}")
    mask = (img.reshape(img.shape[0], img.shape[1], -1) != 0).any(axis=2)
    if mask.shape != (camera.height, camera.width):
        raise ParticleDataError(f"{path}: a {mask.shape[1]} x {mask.shape[0]} mask, but the frames are {camera.width} x "
                                f"{camera.height}; draw the mask on the first colour frame at its own resolution")
    if not mask.any():
        raise ParticleDataError(f"{path}: the mask covers nothing (every pixel 0); {fix}")
    return mask


def open_rgbd_recording(folder, *, objects=("bottle", "cup"), depth_scale: float = TUM_DEPTH_SCALE,
                        masks: str = "png", max_difference_s: float = MAX_DIFFERENCE_S) -> RgbdRecording:
    """Check the recording at ``folder`` (see the module) and return its frames in time order.

    ``masks="png"`` reads ``masks/<object>.png`` for each of ``objects``; any other value
    leaves the masks to a segmenter. Reads the frame headers, the first depth frame and the
    masks; no frame is tracked."""
    folder = Path(folder)
    if isinstance(depth_scale, bool) or not isinstance(depth_scale, (int, float)) or not (
            math.isfinite(depth_scale) and depth_scale > 0):
        raise ParticleDataError(f"--depth-scale {depth_scale!r}: expected the depth PNGs' units per metre "
                                "(TUM: 5000, millimetres: 1000)")
    if not folder.is_dir():
        raise ParticleDataError(f"{folder}: no such recording folder; give the folder holding rgb.txt, depth.txt, "
                                "rgb/, depth/, camera.json and masks/")
    camera = load_recording_camera(folder / CAMERA_FILE)
    colour = _frame_files(folder, "rgb.txt", "colour")
    depth = _frame_files(folder, "depth.txt", "depth")
    if len(colour) != len(depth):
        raise ParticleDataError(f"{folder}: rgb.txt lists {len(colour)} colour frames but depth.txt {len(depth)} depth "
                                "frames; every colour frame needs its depth frame (keep the pairs TUM's associate.py "
                                "finds in both lists)")
    pairs = associate([t for t, _ in colour], [t for t, _ in depth], max_difference_s)
    if len(pairs) < len(colour):
        lone = sorted(set(range(len(colour))) - {i for i, _ in pairs})[0]
        t = colour[lone][0]
        nearest = min((abs(t - d), d) for d, _ in depth)
        raise ParticleDataError(f"{folder}: {len(colour) - len(pairs)} colour frame(s) have no depth frame within "
                                f"{max_difference_s:g} s (first: {t:.6f}; nearest depth {nearest[1]:.6f}, "
                                f"{nearest[0]:.3f} s away); rgb.txt and depth.txt must use the same clock")
    pairs.sort(key=lambda p: colour[p[0]][0])
    if len(pairs) < 2:
        raise ParticleDataError(f"{folder}: only {len(pairs)} frame; a recording needs at least 2")
    rgb_files = [colour[i][1] for i, _ in pairs]
    depth_files = [depth[j][1] for _, j in pairs]
    for path in rgb_files:
        _check_png(path, camera, "colour", depth_scale)
    for path in depth_files:
        _check_png(path, camera, "depth", depth_scale)
    _check_depth_units(depth_files[0], depth_scale)
    loaded = None
    if masks == "png":
        loaded = {name: _load_mask(folder / MASKS_DIR / f"{name}.png", name, camera) for name in objects}
    phase_file = next((folder / f for f in PHASE_FILES if (folder / f).is_file()), None)
    rec = RgbdRecording(folder=folder, rgb_files=rgb_files, depth_files=depth_files,
                        timestamps=np.array([colour[i][0] for i, _ in pairs]), camera=camera,
                        depth_scale=float(depth_scale), masks=loaded, phase_file=phase_file)
    if phase_file is not None:
        check_phase_lengths(rec.phases(), str(phase_file), "the file's")
    return rec


# ----------------------------------------------------------------------------- writing

def phase_ranges(labels: list[str]) -> dict[str, list[int]]:
    """Per-frame labels (pick, then pour, then place) -> {phase: [start, end)} as phases.json holds."""
    ranges: dict[str, list[int]] = {}
    for t, label in enumerate(labels):
        if label not in ACTIONS:
            raise ParticleDataError(f"phases: frame {t} has label {label!r}; expected one of {list(ACTIONS)}")
        if label in ranges and ranges[label][1] != t:
            raise ParticleDataError(f"phases: {label!r} comes back at frame {t}; the phases run pick, pour, place once")
        ranges.setdefault(label, [t, t])[1] = t + 1
    return ranges


def write_tum_rgbd(folder, rgb_frames, depth_frames_m, fps: float, camera: CameraModel, masks: dict,
                   phases=None, depth_scale: float = TUM_DEPTH_SCALE, start_time_s: float = 0.0) -> Path:
    """Write a recording in the TUM RGB-D layout (see the module) at ``folder`` (new or empty).

    ``rgb_frames``: (H, W, 3) uint8 RGB; ``depth_frames_m``: (H, W) metres (non-finite, <= 0 or
    beyond the 16-bit range: written as 0, no reading); ``masks``: {object: (H, W) bool} of the
    first frame; ``phases``: per-frame labels or {phase: [start, end]} (phases.json), or None.
    Frame k is stamped ``start_time_s + k / fps``."""
    import cv2

    folder = Path(folder)
    if folder.exists() and (not folder.is_dir() or any(folder.iterdir())):
        raise ParticleDataError(f"{folder}: exists and is not an empty folder; write the recording into a new one")
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not fps > 0:
        raise ParticleDataError(f"fps {fps!r}: expected a positive frame rate")
    if not (isinstance(depth_scale, (int, float)) and depth_scale > 0):
        raise ParticleDataError(f"depth_scale {depth_scale!r}: expected units per metre (TUM: 5000)")
    rgb_frames, depth_frames_m = list(rgb_frames), list(depth_frames_m)
    size = (camera.height, camera.width)
    if not rgb_frames or len(rgb_frames) != len(depth_frames_m):
        raise ParticleDataError(f"write_tum_rgbd: {len(rgb_frames)} colour and {len(depth_frames_m)} depth frames; "
                                "give the same number, at least one")
    for k, (rgb, depth) in enumerate(zip(rgb_frames, depth_frames_m)):
        if np.shape(rgb) != (*size, 3) or np.asarray(rgb).dtype != np.uint8 or np.shape(depth) != size:
            raise ParticleDataError(f"write_tum_rgbd: frame {k}: colour {np.shape(rgb)}, depth {np.shape(depth)}; "
                                    f"expected (H, W, 3) uint8 and (H, W) = {size} (the camera's size)")
    for name, mask in masks.items():
        if np.shape(mask) != size or not np.asarray(mask).any():
            raise ParticleDataError(f"write_tum_rgbd: mask of {name!r}: shape {np.shape(mask)}, expected a non-empty {size}")
    if phases is not None and not isinstance(phases, dict):
        labels = list(phases)
        if len(labels) != len(rgb_frames):
            raise ParticleDataError(f"write_tum_rgbd: {len(labels)} phase labels for {len(rgb_frames)} frames")
        phases = phase_ranges(labels)
    for sub in ("rgb", "depth", MASKS_DIR):
        (folder / sub).mkdir(parents=True, exist_ok=True)
    stamps = [f"{start_time_s + k / fps:.6f}" for k in range(len(rgb_frames))]
    limit = np.iinfo(np.uint16).max
    for stamp, rgb, depth in zip(stamps, rgb_frames, depth_frames_m):
        cv2.imwrite(str(folder / "rgb" / f"{stamp}.png"), cv2.cvtColor(np.asarray(rgb), cv2.COLOR_RGB2BGR))
        units = np.round(np.nan_to_num(np.asarray(depth, dtype=np.float64), nan=0.0, posinf=0.0) * depth_scale)
        units[(units <= 0) | (units > limit)] = 0
        cv2.imwrite(str(folder / "depth" / f"{stamp}.png"), units.astype(np.uint16))
    for kind, title in (("rgb", "color images"), ("depth", "depth maps")):
        lines = [f"# {title}", f"# file: '{folder.name}'", "# timestamp filename"]
        lines += [f"{s} {kind}/{s}.png" for s in stamps]
        (folder / f"{kind}.txt").write_text("\n".join(lines) + "\n")
    (folder / CAMERA_FILE).write_text(json.dumps(camera.to_dict(), indent=2))
    for name, mask in masks.items():
        cv2.imwrite(str(folder / MASKS_DIR / f"{name}.png"), np.asarray(mask, dtype=bool).astype(np.uint8) * 255)
    if phases is not None:
        (folder / "phases.json").write_text(json.dumps(phases))
    return folder
