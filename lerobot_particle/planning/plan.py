"""From candidate particle trajectories to the rigid object poses a robot executes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import (
    FeatureStats,
    GeometryError,
    batch_trajectory_features,
    correct_rotation,
    corrected_features,
    mahalanobis_select,
    mahalanobis_sq,
    poses_from_track,
    savgol_smooth,
    trajectory_features,
)

#: what the rotation correction aims at: the thesis' mean relative angle (4.4), or the share of
#: that correction that leaves the candidate's features closest to the demonstrations' (D_M²)
CORRECTION_TARGETS = ("mean", "least_d2")


@dataclass(frozen=True)
class Plan:
    """A chosen trajectory and its poses.

    ``track`` (T, N, 3) is the selected (and corrected) candidate; ``poses`` (T, 4, 4) the
    object poses along it (same frame as the candidates, metres); ``features`` (M, 3) and
    ``scores`` (M,) are every candidate's eq. 4.9 features and D_M² (eq. 4.8).
    """

    index: int
    track: np.ndarray
    poses: np.ndarray
    features: np.ndarray
    scores: np.ndarray


def plan_from_candidates(
    candidates,
    target_points,
    stats: FeatureStats,
    *,
    select: bool = True,
    correct: bool = True,
    correction_fraction: float = 0.25,
    smoothing_window: int = 0,
    index: int | None = None,
    pose_reference: str = "previous",
    correction_target: str = "mean",
    features: np.ndarray | None = None,
) -> Plan:
    """Thesis 4.4 then 4.3.2 on M candidate tracks (M, T, N, 3) of the moving object.

    ``select``: pick the candidate of smallest Mahalanobis distance to ``stats`` (eq. 4.10);
    otherwise candidate 0 (single inference). ``correct``: blend the relative-orientation
    deviation from ``stats.mean[2]`` in over the final ``correction_fraction`` of steps.
    ``smoothing_window`` > 0: Savitzky-Golay (order 3) over time of the selected track before
    the correction and the poses; generated clouds jitter from frame to frame, and chained
    Kabsch steps turn that jitter into rotations a controller cannot follow (4.3.1 smooths
    the training tracks the same way, with a window of 5). ``index``: execute this candidate
    instead (the scores are still computed), e.g. the best one an arm can follow.
    ``pose_reference``: see :func:`~lerobot_particle.geometry.poses_from_track`.
    ``correction_target``: ``"mean"`` sets θ_rel to μ_a's (the thesis); ``"least_d2"`` applies
    the share s ∈ {0, 0.1, …, 1} of that correction whose track has the smallest D_M², so the
    correction never moves the plan away from the demonstrations' features (s = 0: none) —
    the correction also turns θ_rot, which the thesis' rule ignores.
    ``features``: the candidates' eq. 4.9 features (M, 3) when already computed (a plan's
    ``features``: planning another candidate of the same set need not compute them again).
    """
    if correction_target not in CORRECTION_TARGETS:
        raise GeometryError(f"correction_target: expected one of {CORRECTION_TARGETS}, got {correction_target!r}")
    cand = np.asarray(candidates, dtype=np.float64)
    if cand.ndim != 4 or cand.shape[-1] != 3 or cand.shape[0] == 0:
        raise GeometryError(f"candidates: expected shape (M, T, N, 3), got {cand.shape}")
    if not isinstance(stats, FeatureStats):
        raise GeometryError(f"stats: expected a FeatureStats, got {type(stats).__name__}")
    if features is None:
        features = batch_trajectory_features(cand, target_points)
    elif np.shape(features) != (len(cand), 3):
        raise GeometryError(f"features: expected ({len(cand)}, 3), one row per candidate, got {np.shape(features)}")
    if select:
        best, scores = mahalanobis_select(features, stats.mean, stats.cov)
    else:
        best, scores = 0, np.full(len(cand), np.nan)
    if index is None:
        index = best
    elif not 0 <= int(index) < len(cand):
        raise GeometryError(f"index {index} out of range for {len(cand)} candidates")
    index = int(index)
    track = cand[index]
    if smoothing_window:
        window = min(int(smoothing_window) | 1, track.shape[0] - (1 - track.shape[0] % 2))
        if window > 3:
            track = savgol_smooth(track, window=window, order=3)
    if correct:
        mean_rel = float(np.clip(stats.mean[2], 0.0, np.pi))
        if correction_target == "mean":
            track = correct_rotation(track, target_points, mean_rel, correction_fraction)
        else:
            track = least_d2_correction(track, target_points, stats, correction_fraction)
    return Plan(index=index, track=track, poses=poses_from_track(track, pose_reference), features=features, scores=scores)


def least_d2_correction(track, target_points, stats: FeatureStats, fraction: float = 0.25, shares: int = 10) -> np.ndarray:
    """The rotation correction of 4.4 scaled to the share s ∈ {0, 1/shares, …, 1} of δ = μ_θrel − θ_rel
    whose corrected track (T, N, 3) has the smallest D_M² under ``stats`` (s = 0: the track unchanged).
    The shares' features come from :func:`~lerobot_particle.geometry.corrected_features`; only the
    chosen track is built."""
    theta = float(trajectory_features(track, target_points)[2])
    goal = float(np.clip(stats.mean[2], 0.0, np.pi))
    angles = np.clip(theta + np.arange(1, shares + 1) / shares * (goal - theta), 0.0, np.pi)
    features = np.concatenate([trajectory_features(track, target_points)[None],
                               corrected_features(track, target_points, angles)])
    scores = mahalanobis_sq(features, stats.mean, stats.cov)
    best = int(np.argmin(scores))  # the first of equal scores, the unchanged track among them
    return np.asarray(track, dtype=np.float64) if best == 0 else correct_rotation(track, target_points, float(angles[best - 1]),
                                                                                  fraction)


@dataclass(frozen=True)
class Feasibility:
    """The arm check of the executed path: ``tried`` candidates, the ``spin_deg`` and
    ``pose_reference`` that were executed, the first failing step (-1: none), the joints at
    the end ``q_end`` (n,) rad and the smallest joint-limit margin (rad) along the path."""

    arm: str
    feasible: bool
    tried: int
    pose_reference: str
    spin_deg: float
    first_failure: int
    q_end: np.ndarray
    min_margin_rad: float
    lift_m: float = 0.0  # the most the path was raised by (feasibility_lifts_m before the tilt, or over the scene cloud or the cup)


@dataclass(frozen=True)
class PlanResult:
    """What one scene's plan executes.

    ``plan``: the chosen candidate's :class:`Plan` (cup frame); ``candidates`` (M, T, N, 3)
    cup frame; ``cup_centre`` (3,) world; ``target_cup`` (N, 3) the target cloud, cup frame;
    ``poses_world`` (K, 4, 4) the object's poses; ``actions`` (K, 7) ``relative_pose_wxyz``;
    ``feasibility`` (None without an arm); ``stages``: each label's result when a chain of
    labels was planned (the last stage's fields are repeated at the top). ``pour_point``: None
    when the pour-point correction is off for the label, "corrected", or "not corrected: <why>"
    (the observed object is not upright, so its opening cannot be read; the plan is executed
    as generated and a warning is logged).
    """

    label: str
    plan: Plan
    candidates: np.ndarray
    cup_centre: np.ndarray
    target_cup: np.ndarray
    poses_world: np.ndarray
    actions: np.ndarray
    feasibility: Feasibility | None = None
    stages: tuple[PlanResult, ...] = ()
    pour_point: str | None = None
    obstacle_clearance_m: float | None = None  # the carried bottle's closest to the scene cloud (m); None: none seen
