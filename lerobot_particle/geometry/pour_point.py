"""Where a trajectory pours: the moving object's opening at its deepest tilt, relative to the
target (cup), and the correction that moves it to where the demonstrations pour.

Beyond the thesis. Its rotation correction (4.4) moves a generated trajectory's final
orientation to the demonstrations' mean; nothing corrects *where* the opening ends up, and a
generated pour lands centimetres off: the learned motion's pour point scatters about the cup's
axis by several times the demonstrators' own spread. :func:`pour_point_offset` measures it from
the particle track alone, the same way on demonstrations and samples; :func:`correct_pour_point`
shifts a track so that its opening pours at the demonstrations' mean, held there while the
object is tilted far enough to pour, the shift ramped in while it is carried to the tilt.

Frames are z-up (world or the cup frame of 4.3.1), metres. The offset ``(along, lateral,
above_rim)`` is that of ``gym_pour.pour_geometry``: horizontally from the target's vertical
axis, ``along`` the horizontal direction from the moving object's start to the target (< 0:
short of the axis), ``lateral`` to its left, and the height above the target cloud's top.
"""

from __future__ import annotations

import numpy as np

from . import _checks
from .errors import GeometryError
from .features import moving_axis
from .rigid import kabsch_batch, min_jerk, vertical_axis_xy

POUR_POINT_NAMES = ("along_pour_m", "lateral_m", "above_rim_m")
UP = np.array([0.0, 0.0, 1.0])
#: a first frame whose long axis leans further is not upright (place starts tilted)
MAX_START_TILT_DEG = 30.0
#: past this tilt the opening faces down and the contents flow out (degrees from upright)
FLOW_TILT_DEG = 90.0


def opening_point(points) -> np.ndarray:
    """The opening (3,) of an upright round object (a bottle) from points on its visible surface
    (N >= 3, 3): on its vertical axis at the cloud's top.

    The axis (:func:`~lerobot_particle.geometry.rigid.vertical_axis_xy`, unbiased by the half
    of the object a camera sees) is fitted to the lower half of the points by height: a bottle
    narrows at its neck, and one circle through body and neck is pulled towards the camera. The
    top is the highest point: of the 25 points the model sees, a quantile lies centimetres below
    the opening.
    """
    pts = _checks.points(points, "points", min_points=3)
    tilt = float(np.degrees(np.arccos(np.clip(moving_axis(pts) @ UP, -1.0, 1.0))))
    if tilt > MAX_START_TILT_DEG:
        raise GeometryError(f"points: the object's long axis is {tilt:.0f} deg from vertical (at most "
                            f"{MAX_START_TILT_DEG:.0f}); the opening is read from an upright first frame")
    low = pts[pts[:, 2] <= np.median(pts[:, 2])]
    centre_xy, _ = vertical_axis_xy(low if len(low) >= 3 else pts)
    return np.array([centre_xy[0], centre_xy[1], float(pts[:, 2].max())])


def _carried(track: np.ndarray, point: np.ndarray, axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``point`` and ``axis`` of frame 0 carried rigidly (Kabsch from frame 0) to every frame: (T, 3) each."""
    R, d = kabsch_batch(np.repeat(track[:1], len(track), axis=0), track)
    return np.einsum("tij,j->ti", R, point) + d, np.einsum("tij,j->ti", R, axis)


def opening_offsets(track, target_points) -> tuple[np.ndarray, np.ndarray]:
    """Per frame the opening's offset ``(along, lateral, above_rim)`` (T, 3) metres from the
    target and the object's tilt (T,) degrees.

    ``track`` (T, N, 3) moves a round object that starts upright; ``target_points`` (N_t, 3) is
    the static target at t = 0. The opening is :func:`opening_point` of frame 0, carried by the
    rigid motion from frame 0 (Kabsch) to every frame; the tilt is that of the object's axis,
    vertical at frame 0.
    """
    trk = _checks.track(track, "track", min_points=3)
    tgt = _checks.points(target_points, "target_points", min_points=3)
    opening, axes = _carried(trk, opening_point(trk[0]), UP)
    u, v, cup_xy = _pour_axes(opening[0], tgt)
    rel = opening[:, :2] - cup_xy
    offsets = np.stack([rel @ u, rel @ v, opening[:, 2] - tgt[:, 2].max()], axis=1)
    return offsets, np.degrees(np.arccos(np.clip(axes @ UP, -1.0, 1.0)))


def _pour_axes(opening0: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The horizontal unit vectors along the pour (from the object's start towards the target's
    axis) and to its left, and the target's axis (x, y)."""
    cup_xy, _ = vertical_axis_xy(target)
    towards = cup_xy - opening0[:2]
    if np.linalg.norm(towards) < 1e-6:
        raise GeometryError("track: the moving object starts on the target's axis; the pour direction is undefined")
    u = towards / np.linalg.norm(towards)
    return u, np.array([-u[1], u[0]]), cup_xy


def check_pourable(moving_points, target_points) -> None:
    """Raise :class:`GeometryError` unless the pour point can be read from this scene: the moving
    object (N, 3) upright (:func:`opening_point`) and off the target's (N_t, 3) vertical axis."""
    _pour_axes(opening_point(moving_points), _checks.points(target_points, "target_points", min_points=3))


def pour_point_offset(track, target_points) -> tuple[np.ndarray, int]:
    """The opening's offset ``(along, lateral, above_rim)`` (3,) metres from the target at the
    track's deepest tilt (:func:`opening_offsets`), and that frame's index: where it pours."""
    offsets, tilt = opening_offsets(track, target_points)
    k = int(np.argmax(tilt))
    return offsets[k], k


def pour_point_shift(track, target_points, goal_offset_m, components=(True, True, True),
                     hold_from_tilt_deg: float | None = FLOW_TILT_DEG) -> np.ndarray:
    """The translation (T, 3) per frame that moves the pour point of ``track`` (T, N, 3) to
    ``goal_offset_m`` (3,) ``(along, lateral, above_rim)``; ``components`` chooses which of the
    three are corrected.

    ``hold_from_tilt_deg`` (default :data:`FLOW_TILT_DEG`): from the first to the last frame
    tilted at least this far (the grains flow) the opening is held at the goal horizontally,
    every frame; a generated pour that drifts across the cup while tilted pours past its far
    rim, a person holds the opening still. None, or a track that never tilts that far: the
    deepest tilt's frame only. The horizontal shift ramps in (minimum jerk) from 0 at the first
    frame to the first held frame and stays as it was at the last one after it; the vertical
    one ramps in while the object tilts (from the first frame tilted half as far as the deepest
    tilt, or :data:`FLOW_TILT_DEG` / 2 if that is less, to the deepest tilt) and stays. So the
    object starts where it was observed, is not lowered while it is carried, and returns
    upright without a jump.
    """
    goal = np.asarray(goal_offset_m, dtype=np.float64)
    if goal.shape != (3,) or not np.all(np.isfinite(goal)):
        raise GeometryError(f"goal_offset_m: expected a finite (along, lateral, above_rim) 3-vector in metres, got {goal!r}")
    mask = np.asarray(components, dtype=bool)
    if mask.shape != (3,):
        raise GeometryError(f"components: expected 3 booleans (along, lateral, above_rim), got {components!r}")
    trk = _checks.track(track, "track", min_points=3)
    tgt = _checks.points(target_points, "target_points", min_points=3)
    offsets, tilt = opening_offsets(trk, tgt)
    k = int(np.argmax(tilt))
    if k == 0:  # never tilts: nothing pours
        return np.zeros((len(trk), 3))
    pouring = np.nonzero(tilt >= hold_from_tilt_deg)[0] if hold_from_tilt_deg is not None else np.zeros(0, int)
    first, last = (int(pouring[0]), int(pouring[-1])) if pouring.size else (k, k)
    u, v, _ = _pour_axes(opening_point(trk[0]), tgt)
    delta = np.where(mask, goal - offsets, 0.0)  # (T, 3) in (along, lateral, up)
    per_frame = np.concatenate([delta[:, :1] * u + delta[:, 1:2] * v, delta[:, 2:]], axis=1)
    shift = np.empty((len(trk), 3))
    # horizontally: ramped in to the first frame that pours, held while it pours, then kept
    tau = np.arange(first + 1) / first
    shift[: first + 1, :2] = min_jerk(tau)[:, None] * per_frame[first, :2]
    shift[first: last + 1, :2] = per_frame[first: last + 1, :2]
    shift[last + 1:, :2] = per_frame[last, :2]
    # the height: ramped in while the object tilts (from half the flow tilt to the deepest tilt)
    # and kept, so that the bottle is not lowered while it is carried: held from the first pouring
    # frame, or ramped in from the first frame, it lowered the carried bottle into plans the arm
    # could not follow or onto the table (docs/history.md, step 11)
    start = int(np.nonzero(tilt >= 0.5 * min(float(tilt[k]), FLOW_TILT_DEG))[0][0])
    tau = np.clip((np.arange(len(trk)) - start) / max(k - start, 1), 0.0, 1.0)
    shift[:, 2] = min_jerk(tau) * per_frame[k, 2]
    return shift


def correct_pour_point(track, target_points, goal_offset_m, components=(True, True, True),
                       hold_from_tilt_deg: float | None = FLOW_TILT_DEG) -> np.ndarray:
    """``track`` (T, N, 3) moved by :func:`pour_point_shift`: it pours at ``goal_offset_m``."""
    return _checks.track(track, "track", min_points=3) + pour_point_shift(track, target_points, goal_offset_m,
                                                                          components, hold_from_tilt_deg)[:, None, :]
