"""Phase segmentation of a demonstration into pick / pour / place (thesis 4.2.1).

The thesis segmented by hand; here a phase file does the same, and
:func:`segment_phases` finds the phases from the bottle's own motion:

- *pick* runs from the start through lift-off until the lift stroke ends: the first dip of
  the bottle's speed after lift-off (or, in one continuous stroke, where the motion turns
  horizontal), and at the latest where the tilt begins;
- *pour* runs from there — carrying the bottle to the cup and tilting it — until the
  bottle starts turning back from its largest tilt (the hold while grains run out belongs
  to *pour*);
- *place* is the rest: the bottle turns upright and is set down.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..geometry import GeometryError, clean_tracks, fill_rigid_gaps, kabsch_batch, savgol_smooth
from .errors import ParticleDataError
from .prepared import ACTIONS


@dataclass(frozen=True)
class PhaseSegmentation:
    """Frame indices: pour starts at ``pour_start``, place at ``place_start`` (T frames)."""

    pour_start: int
    place_start: int
    num_frames: int
    lift_off: int | None = None
    set_down: int | None = None
    max_tilt_rad: float = float("nan")

    def labels(self) -> list[str]:
        return phases_from_boundaries(self.num_frames, self.pour_start, self.place_start)


def phases_from_boundaries(num_frames: int, pour_start: int, place_start: int) -> list[str]:
    """Per-frame labels: [0, pour_start) pick, [pour_start, place_start) pour, then place."""
    if not (0 < pour_start < place_start < num_frames):
        raise ParticleDataError(
            f"phase boundaries: need 0 < pour_start < place_start < T; got pour_start={pour_start}, "
            f"place_start={place_start}, T={num_frames}"
        )
    return ["pick"] * pour_start + ["pour"] * (place_start - pour_start) + ["place"] * (num_frames - place_start)


#: The shortest phase preparation accepts (Savitzky-Golay (5, 2) needs 5 frames).
MIN_PHASE_FRAMES = 5


def check_phase_lengths(phases: list[str], where: str, how: str, min_frames: int = MIN_PHASE_FRAMES) -> None:
    """Raise :class:`ParticleDataError` if a phase of ``phases`` has fewer than ``min_frames``
    frames (``how`` says where the phases came from, for the message)."""
    start = 0
    for t in range(1, len(phases) + 1):
        if t == len(phases) or phases[t] != phases[start]:
            if t - start < min_frames:
                fix = ("the bottle's motion did not segment cleanly; give a phases.json "
                       '({"pick": [0, a], "pour": [a, b], "place": [b, T]})' if how == "automatic"
                       else "fix the phase file")
                raise ParticleDataError(f"{where}: {how} phases give {phases[start]!r} only {t - start} frame(s) "
                                        f"(frames {start}-{t - 1}); each phase needs at least {min_frames}; {fix}")
            start = t


def load_phase_file(path, num_frames: int) -> list[str]:
    """Per-frame labels from a phase file.

    JSON: ``{"pick": [start, end], "pour": [start, end], "place": [start, end]}`` with
    inclusive-exclusive frame ranges that tile [0, T). CSV: rows ``phase,start,end``.
    """
    path = Path(path)
    if not path.is_file():
        raise ParticleDataError(f"{path}: phase file not found")
    try:
        if path.suffix.lower() == ".json":
            ranges = {k: (int(v[0]), int(v[1])) for k, v in json.loads(path.read_text()).items()}
        else:
            with path.open() as f:
                ranges = {row[0].strip(): (int(row[1]), int(row[2])) for row in csv.reader(f) if row and not row[0].startswith("#")}
    except (ValueError, TypeError, IndexError, KeyError, AttributeError, UnicodeDecodeError, OSError) as exc:
        raise ParticleDataError(f"{path}: cannot read phase ranges ({exc}); expected phase -> [start, end]") from None
    if set(ranges) != set(ACTIONS):
        raise ParticleDataError(f"{path}: phases {sorted(ranges)}; expected exactly {list(ACTIONS)}")
    order = sorted(ranges.items(), key=lambda kv: kv[1][0])
    if [k for k, _ in order] != list(ACTIONS) or order[0][1][0] != 0 or order[-1][1][1] != num_frames or any(
        a[1][1] != b[1][0] for a, b in zip(order, order[1:])
    ):
        raise ParticleDataError(f"{path}: ranges {ranges} must tile [0, {num_frames}) in the order pick, pour, place")
    return phases_from_boundaries(num_frames, ranges["pour"][0], ranges["place"][0])


def segment_phases(
    bottle_track,
    valid=None,
    *,
    tilt_onset_rad: float = math.radians(12.0),
    hold_margin_rad: float = math.radians(6.0),
    min_pour_tilt_rad: float = math.radians(60.0),
    lift_m: float = 0.01,
) -> PhaseSegmentation:
    """Find pick / pour / place from a bottle track (T, N, 3) in a z-up frame, metres.

    The tilt θ(t) is the Kabsch-Umeyama rotation angle from frame 0 (Savitzky-Golay
    smoothed). Lift-off and set-down are the first and last frames with the centroid
    ``lift_m`` above its start. Pour starts after the first local minimum of the centroid
    speed (below half the stroke's peak) after lift-off — else where the motion first turns
    horizontal — and at the latest where the tilt exceeds ``tilt_onset_rad``; it ends after
    the last frame within ``hold_margin_rad`` of the largest tilt.
    Raises :class:`ParticleDataError` when the bottle never tilts past ``min_pour_tilt_rad``.
    """
    try:
        cleaned = clean_tracks(*fill_rigid_gaps(bottle_track, valid)) if valid is not None else clean_tracks(bottle_track)
        trk = cleaned.tracks
        if len(trk) >= 5:
            trk = savgol_smooth(trk)
        R, _ = kabsch_batch(np.repeat(trk[:1], len(trk), axis=0), trk)
    except GeometryError as exc:
        raise ParticleDataError(f"segment_phases: {exc}") from None
    tilt = np.arccos(np.clip((np.trace(R, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0))
    T = len(trk)
    peak = float(tilt.max())
    if peak < min_pour_tilt_rad:
        raise ParticleDataError(
            f"segment_phases: the bottle tilts at most {math.degrees(peak):.1f} deg, less than "
            f"{math.degrees(min_pour_tilt_rad):.0f} deg; this demonstration has no pour (give a phase file)"
        )
    tilt_onset = int(np.argmax(tilt > tilt_onset_rad))
    near_peak = np.flatnonzero(tilt >= peak - hold_margin_rad)
    place_start = int(near_peak[-1]) + 1
    centroid = trk.mean(axis=1)
    height = centroid[:, 2] - centroid[0, 2]
    lifted = np.flatnonzero(height > lift_m)
    pour_start = tilt_onset
    if lifted.size and lifted[0] < tilt_onset:
        v = np.diff(centroid, axis=0)  # v[t] = motion from frame t to t + 1
        speed = np.convolve(np.linalg.norm(v, axis=1), np.ones(3) / 3.0, mode="same")
        # a lift and a carry are separate strokes: the first speed dip after lift-off ends the pick
        for t in range(int(lifted[0]), min(tilt_onset, len(speed) - 1)):
            peak_so_far = float(speed[lifted[0] - 1 if lifted[0] > 0 else 0: t + 1].max())
            if speed[t] <= speed[t - 1] and speed[t] <= speed[t + 1] and speed[t] < 0.5 * peak_so_far:
                pour_start = t + 1
                break
        else:  # one continuous stroke: the pick ends where the motion turns horizontal
            speed_xy, speed_z = np.linalg.norm(v[:, :2], axis=1), np.abs(v[:, 2])
            transport = np.flatnonzero((speed_xy > speed_z) & (np.arange(len(v)) >= lifted[0]))
            if transport.size and transport[0] < tilt_onset:
                pour_start = int(transport[0])
    pour_start = max(pour_start, 1)
    place_start = min(max(place_start, pour_start + 1), T - 1)
    return PhaseSegmentation(
        pour_start=pour_start,
        place_start=place_start,
        num_frames=T,
        lift_off=int(lifted[0]) if lifted.size else None,
        set_down=int(lifted[-1]) + 1 if lifted.size else None,
        max_tilt_rad=peak,
    )
