"""Candidate scoring (thesis 4.4): features of eq. 4.9, Mahalanobis selection (eq. 4.8, 4.10)
and the rotation correction over the final 25 % of a trajectory.

Tracks are in a z-up frame (world, or the cup-centred frame of 4.3.1); angles in radians.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from . import _checks
from .errors import GeometryError
from .rigid import kabsch_umeyama, principal_axes, rotation_angle

FEATURE_NAMES = ("d_inter_m", "theta_rot_rad", "theta_rel_rad")
UP = np.array([0.0, 0.0, 1.0])


def _signed_up(axis: np.ndarray, up: np.ndarray) -> np.ndarray:
    return axis if axis @ up >= 0 else -axis


def moving_axis(points, up=UP) -> np.ndarray:
    """First principal axis (largest variance) of a cloud, signed to point along ``up``."""
    _, axes = principal_axes(points)
    return _signed_up(axes[:, 0], np.asarray(up, dtype=np.float64))


def target_axis(points, up=UP) -> np.ndarray:
    """The target's principal axis closest to ``up``, signed along ``up``.

    A cup can be wider than tall, so its first principal axis may lie flat; its most
    vertical principal axis is its symmetry axis either way.
    """
    up = np.asarray(up, dtype=np.float64)
    _, axes = principal_axes(points)
    best = int(np.argmax(np.abs(axes.T @ up)))
    return _signed_up(axes[:, best], up)


def trajectory_features(moving_track, target_points, *, up=UP) -> np.ndarray:
    """Feature vector f = (d_inter, θ_rot, θ_rel) of eq. 4.9, shape (3,), metres and radians.

    - ``d_inter``: mean over all timesteps of the distance between the moving object's
      centroid and the target's centroid (Table 4.1: pour ≈ 0.21 m).
    - ``θ_rot``: angle of the net rotation from the first to the last frame, from
      Kabsch-Umeyama between the two clouds (pour ≈ 135°, pick ≈ 3°).
    - ``θ_rel``: at the last frame, the angle between the moving object's first principal
      axis and the target's vertical principal axis. The moving axis is taken at t = 0,
      signed to point along ``up``, and carried by the rigid rotation of ``θ_rot``, so it
      never flips sign mid-trajectory (pour ≈ 132°). The thesis' sign rule ("first element
      positive") is undefined for upright axes; that is the cause of its ±75° spread for
      *place*. Here *place*, which starts tilted and ends upright, reads near 180°.

    ``moving_track`` is (T, N, 3) with a non-collinear first frame; ``target_points``
    (N_t, 3) is the static target (cup) at t = 0.
    """
    trk = _checks.track(moving_track, "moving_track", min_points=3)
    tgt = _checks.points(target_points, "target_points", min_points=3)
    up = np.asarray(up, dtype=np.float64)
    target_centroid = tgt.mean(axis=0)
    d_inter = float(np.linalg.norm(trk.mean(axis=1) - target_centroid, axis=-1).mean())
    R, _ = kabsch_umeyama(trk[0], trk[-1])
    theta_rot = float(rotation_angle(R))
    a_end = R @ moving_axis(trk[0], up)
    c = target_axis(tgt, up)
    theta_rel = float(np.arccos(np.clip(a_end @ c, -1.0, 1.0)))
    return np.array([d_inter, theta_rot, theta_rel])


def batch_trajectory_features(candidates, target_points, *, up=UP) -> np.ndarray:
    """:func:`trajectory_features` of M candidate tracks (M, T, N, 3) -> (M, 3)."""
    cand = np.asarray(candidates, dtype=np.float64)
    if cand.ndim != 4 or cand.shape[-1] != 3 or cand.shape[0] == 0:
        raise GeometryError(f"candidates: expected shape (M, T, N, 3), got {cand.shape}")
    return np.stack([trajectory_features(c, target_points, up=up) for c in cand])


def initial_distance(moving_points, target_points) -> float:
    """Distance (metres) between the moving and the target cloud's centroids at t = 0, the
    variable the thesis (5.6) proposes to condition the selection on."""
    m = _checks.points(moving_points, "moving_points", min_points=1)
    t = _checks.points(target_points, "target_points", min_points=1)
    return float(np.linalg.norm(m.mean(axis=0) - t.mean(axis=0)))


@dataclass(frozen=True)
class FeatureStats:
    """Per-action feature distribution: mean μ_a (3,), covariance Σ_a (3, 3), sample count.

    Optionally (thesis 5.6, beyond its experiments) the features' linear dependence on the
    initial distance d_0 (:func:`initial_distance`): ``distance_mean_m`` (d̄_0), ``distance_slope``
    (3,) (feature units per metre) and ``residual_cov`` (3, 3), so that
    :meth:`at_initial_distance` gives μ_a(d_0) = μ_a + slope (d_0 − d̄_0) with the residual Σ.

    Optionally (beyond the thesis, its 6.3) the features' linear dependence on the request the
    demonstrations were asked: ``request_mean`` (2,) (the mean fill level and share poured),
    ``request_slope`` (3, 2) (feature units per unit of each) and ``request_residual_cov`` (3, 3),
    so that :meth:`at_request` gives μ_a(c) = μ_a + S (c − c̄) with the residual Σ.

    Optionally (beyond the thesis) where the demonstrations pour: ``pour_point_mean`` (3,) and
    ``pour_point_cov`` (3, 3) of :func:`~lerobot_particle.geometry.pour_point.pour_point_offset`
    (along, lateral, above_rim; metres), kept for an action whose every demonstration starts
    upright; the pour-point correction moves a plan's pour point to that mean.
    """

    mean: np.ndarray
    cov: np.ndarray
    count: int
    distance_mean_m: float | None = None
    distance_slope: np.ndarray | None = None
    residual_cov: np.ndarray | None = None
    pour_point_mean: np.ndarray | None = None
    pour_point_cov: np.ndarray | None = None
    request_mean: np.ndarray | None = None
    request_slope: np.ndarray | None = None
    request_residual_cov: np.ndarray | None = None

    @property
    def distance_conditioned(self) -> bool:
        return self.residual_cov is not None

    @property
    def request_conditioned(self) -> bool:
        return self.request_residual_cov is not None

    def at_request(self, fill: float, share: float) -> FeatureStats:
        """The features' distribution for a bottle filled to ``fill`` of its capacity and asked for
        ``share`` of its content; the initial-distance fit, if any, stays (it applies on top)."""
        if not self.request_conditioned:
            raise GeometryError("these feature statistics carry no fit on the request (prepared from demonstrations "
                                "without observation.pour_request, or all asked the same); select without it")
        c = np.array([fill, share], dtype=np.float64)
        if not np.all(np.isfinite(c)):
            raise GeometryError(f"request: expected a finite fill level and share, got {fill!r}, {share!r}")
        mean = self.mean + self.request_slope @ (c - self.request_mean)
        return dataclasses.replace(self, mean=mean, cov=self.request_residual_cov, request_mean=None, request_slope=None,
                                   request_residual_cov=None)

    def at_initial_distance(self, distance_m: float) -> FeatureStats:
        """The features' distribution for scenes whose objects start ``distance_m`` apart (metres)."""
        if not self.distance_conditioned:
            raise GeometryError("these feature statistics carry no initial-distance fit (prepared before it was kept); "
                                "re-run `lerobot-particle prepare` and retrain, or select without conditioning")
        if not (np.isfinite(distance_m) and distance_m >= 0):
            raise GeometryError(f"distance_m: expected a finite distance >= 0 in metres, got {distance_m}")
        mean = self.mean + self.distance_slope * (float(distance_m) - self.distance_mean_m)
        return FeatureStats(mean=mean, cov=self.residual_cov, count=self.count, pour_point_mean=self.pour_point_mean,
                            pour_point_cov=self.pour_point_cov)

    def to_dict(self) -> dict:
        d = {"mean": self.mean.tolist(), "cov": self.cov.tolist(), "count": int(self.count)}
        if self.distance_conditioned:
            d.update(distance_mean_m=float(self.distance_mean_m), distance_slope=self.distance_slope.tolist(),
                     residual_cov=self.residual_cov.tolist())
        if self.pour_point_mean is not None:
            d.update(pour_point_mean=self.pour_point_mean.tolist(), pour_point_cov=self.pour_point_cov.tolist())
        if self.request_conditioned:
            d.update(request_mean=self.request_mean.tolist(), request_slope=self.request_slope.tolist(),
                     request_residual_cov=self.request_residual_cov.tolist())
        return d

    @classmethod
    def from_dict(cls, d: dict) -> FeatureStats:
        try:
            mean = np.asarray(d["mean"], dtype=np.float64)
            cov = np.asarray(d["cov"], dtype=np.float64)
            count = int(d["count"])
            extra = {}
            if "residual_cov" in d:
                extra = dict(distance_mean_m=float(d["distance_mean_m"]),
                             distance_slope=np.asarray(d["distance_slope"], dtype=np.float64),
                             residual_cov=np.asarray(d["residual_cov"], dtype=np.float64))
            if "pour_point_mean" in d:
                extra.update(pour_point_mean=np.asarray(d["pour_point_mean"], dtype=np.float64),
                             pour_point_cov=np.asarray(d["pour_point_cov"], dtype=np.float64))
            if "request_residual_cov" in d:
                extra.update(request_mean=np.asarray(d["request_mean"], dtype=np.float64).reshape(2),
                             request_slope=np.asarray(d["request_slope"], dtype=np.float64).reshape(3, 2),
                             request_residual_cov=np.asarray(d["request_residual_cov"], dtype=np.float64))
        except (KeyError, TypeError, ValueError) as exc:
            raise GeometryError(f"FeatureStats: expected keys mean, cov, count (and optionally distance_mean_m, "
                                f"distance_slope, residual_cov, pour_point_mean, pour_point_cov, request_mean, request_slope, "
                                f"request_residual_cov); got {d!r} ({exc})") from None
        _check_stats(mean, cov)
        if "residual_cov" in extra:
            _check_stats(extra["distance_slope"], extra["residual_cov"])
        if "pour_point_mean" in extra:
            _check_stats(extra["pour_point_mean"], extra["pour_point_cov"])
        if "request_residual_cov" in extra:
            _check_stats(mean, extra["request_residual_cov"])
        return cls(mean=mean, cov=cov, count=count, **extra)


def fit_feature_stats(features_by_action: dict, initial_distances_by_action: dict | None = None,
                      pour_points_by_action: dict | None = None, requests_by_action: dict | None = None) -> dict[str, FeatureStats]:
    """μ_a and Σ_a per action from {action: (K, 3) features} (eq. 4.8; Table 4.1).

    Needs K >= 2 samples per action; Σ_a is the unbiased sample covariance. With
    ``initial_distances_by_action`` ({action: (K,) metres}) the least-squares line of the
    features on d_0 and its residual covariance are kept too (thesis 5.6) for every action with
    K >= 3 samples (a line and a residual spread need three); an action with two has none, and
    :meth:`FeatureStats.at_initial_distance` says so. ``pour_points_by_action`` ({action: (K_a, 3)
    offsets}, metres; an action may be absent) adds the pour point's mean and covariance for
    each action given with K_a >= 2. ``requests_by_action`` ({action: (K, 2) fill level, share asked})
    adds the least-squares plane of the features on the request and its residual covariance
    (:meth:`FeatureStats.at_request`) for every action with K >= 4 samples whose requests vary.
    """
    if not isinstance(features_by_action, dict) or not features_by_action:
        raise GeometryError("features_by_action: expected a non-empty dict {action: (K, 3) array}")
    stats = {}
    for action, feats in features_by_action.items():
        f = _checks.as_array(feats, f"features_by_action[{action!r}]", ndim=2)
        if len(f) < 2:
            raise GeometryError(f"features_by_action[{action!r}]: need at least 2 samples for a covariance, got {len(f)}")
        extra = {}
        if initial_distances_by_action is not None:
            d = np.asarray(initial_distances_by_action.get(action, ()), dtype=np.float64)
            if d.shape != (len(f),) or not np.all(np.isfinite(d)):
                raise GeometryError(f"initial_distances_by_action[{action!r}]: expected {len(f)} finite distances "
                                    f"(one per feature row), got shape {d.shape}")
        if initial_distances_by_action is not None and len(f) >= 3:
            dc = d - d.mean()
            slope = (dc @ (f - f.mean(axis=0))) / max(float(dc @ dc), 1e-12)  # (3,)
            residual = f - f.mean(axis=0) - dc[:, None] * slope
            extra = dict(distance_mean_m=float(d.mean()), distance_slope=slope,
                         residual_cov=residual.T @ residual / (len(f) - 2))  # two fitted parameters per feature
        pour = None if pour_points_by_action is None else pour_points_by_action.get(action)
        if pour is not None:
            p = _checks.as_array(pour, f"pour_points_by_action[{action!r}]", ndim=2)
            if len(p) < 2:
                raise GeometryError(f"pour_points_by_action[{action!r}]: need at least 2 pour points for a "
                                    f"covariance, got {len(p)}")
            extra.update(pour_point_mean=p.mean(axis=0), pour_point_cov=np.cov(p, rowvar=False))
        if requests_by_action is not None:
            extra.update(_request_fit(f, requests_by_action.get(action), action))
        stats[str(action)] = FeatureStats(mean=f.mean(axis=0), cov=np.cov(f, rowvar=False), count=len(f), **extra)
    return stats


def _request_fit(f: np.ndarray, requests, action) -> dict:
    """The plane of features f (K, 3) on the requests (K, 2) and its residual covariance; {} when
    fewer than 4 samples (three parameters per feature, and a spread) or the requests never vary."""
    c = np.asarray(() if requests is None else requests, dtype=np.float64)
    if c.shape != (len(f), 2) or not np.all(np.isfinite(c)):
        raise GeometryError(f"requests_by_action[{action!r}]: expected {len(f)} finite (fill level, share) rows (one per "
                            f"feature row), got shape {c.shape}")
    cc = c - c.mean(axis=0)
    rank = np.linalg.matrix_rank(cc, tol=1e-9) if len(f) else 0
    if len(f) < 4 or rank == 0:
        return {}
    coef, *_ = np.linalg.lstsq(cc, f - f.mean(axis=0), rcond=None)  # (2, 3); the least-norm one if a column is constant
    residual = f - f.mean(axis=0) - cc @ coef
    return dict(request_mean=c.mean(axis=0), request_slope=coef.T, request_residual_cov=residual.T @ residual / (len(f) - 1 - rank))


def _check_stats(mu: np.ndarray, sigma: np.ndarray) -> None:
    d = mu.shape[0] if mu.ndim == 1 else -1
    if mu.ndim != 1 or sigma.shape != (d, d):
        raise GeometryError(f"stats: mean must be (D,) and cov (D, D); got {mu.shape} and {sigma.shape}")
    if not (np.all(np.isfinite(mu)) and np.all(np.isfinite(sigma))):
        raise GeometryError("stats: mean and cov must be finite")
    if not np.allclose(sigma, sigma.T, atol=1e-12 + 1e-9 * np.abs(sigma).max()):
        raise GeometryError("stats: cov must be symmetric")


def regularized_inverse(sigma, rcond: float = 1e-6) -> np.ndarray:
    """Inverse of a covariance whose eigenvalues are floored at ``rcond`` x the largest.

    A singular or near-singular Σ (too few samples, a constant feature) is thus
    regularised rather than inverted blindly. A clearly indefinite Σ is an error.
    """
    sigma = np.asarray(sigma, dtype=np.float64)
    w, V = np.linalg.eigh(sigma)
    top = float(w.max()) if w.size else 0.0
    if w.min() < -1e-8 * max(top, 1e-300):
        raise GeometryError(f"cov: not positive semi-definite (eigenvalues {w}); is it a covariance?")
    floor = max(top * rcond, 1e-12)
    w = np.maximum(w, floor)
    return (V / w) @ V.T


def mahalanobis_sq(features, mu, sigma) -> np.ndarray:
    """Squared Mahalanobis distance D_M² (eq. 4.8) of each row of ``features`` (M, D)."""
    f = _checks.as_array(features, "candidate_features", ndim=2, last=None)
    mu = np.asarray(mu, dtype=np.float64)
    sigma = np.asarray(sigma, dtype=np.float64)
    _check_stats(mu, sigma)
    if f.shape[1] != mu.shape[0]:
        raise GeometryError(f"candidate_features: expected {mu.shape[0]} features per row, got shape {f.shape}")
    diff = f - mu
    return np.einsum("md,de,me->m", diff, regularized_inverse(sigma), diff)


def mahalanobis_select(candidate_features, mu, sigma) -> tuple[int, np.ndarray]:
    """Index of the candidate with the smallest D_M² (eq. 4.10) and all scores (M,)."""
    scores = mahalanobis_sq(candidate_features, mu, sigma)
    return int(np.argmin(scores)), scores


def relative_angle(moving_track, target_points, *, up=UP) -> float:
    """θ_rel of :func:`trajectory_features` alone (radians)."""
    return float(trajectory_features(moving_track, target_points, up=up)[2])


def _correction_geometry(trk: np.ndarray, tgt: np.ndarray, up) -> tuple[np.ndarray, float, np.ndarray]:
    """(R, θ_rel, n) of a track: the Kabsch rotation from its first to its last frame, the
    relative angle at the last frame and the axis normal to the moving and target axes about
    which :func:`correct_rotation` turns (rotating the moving axis about n by +φ adds φ to θ_rel)."""
    R, _ = kabsch_umeyama(trk[0], trk[-1])
    a = R @ moving_axis(trk[0], up)
    c = target_axis(tgt, up)
    theta = float(np.arccos(np.clip(a @ c, -1.0, 1.0)))
    normal = np.cross(c, a)
    if np.linalg.norm(normal) < 1e-9:  # (anti-)parallel axes: any axis normal to c works
        helper = np.array([1.0, 0.0, 0.0]) if abs(c[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        normal = np.cross(c, helper)
    return R, theta, normal / np.linalg.norm(normal)


def _rotations_about(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """(K, 3, 3) rotations about the unit ``axis`` by ``angles`` (K,) radians (Rodrigues)."""
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + np.sin(angles)[:, None, None] * K + (1.0 - np.cos(angles))[:, None, None] * (K @ K)


def corrected_features(traj, target_points, relative_angles, *, up=UP) -> np.ndarray:
    """(K, 3) :func:`trajectory_features` of ``correct_rotation(traj, target_points, angle)`` for
    each of ``relative_angles`` (K,) (radians), without building the K tracks: the correction
    turns each late frame about its own centroid (d_inter stays), turns the last frame by
    δ = angle − θ_rel about the normal n (θ_rot becomes the angle of R_n(δ) R, Kabsch being
    equivariant to a rotation of its target cloud) and sets θ_rel to the angle."""
    trk = _checks.track(traj, "traj", min_points=3)
    tgt = _checks.points(target_points, "target_points", min_points=3)
    up = np.asarray(up, dtype=np.float64)
    angles = np.asarray(relative_angles, dtype=np.float64).reshape(-1)
    d_inter = float(np.linalg.norm(trk.mean(axis=1) - tgt.mean(axis=0), axis=-1).mean())
    R, theta, normal = _correction_geometry(trk, tgt, up)
    turned = _rotations_about(normal, angles - theta) @ R
    return np.stack([np.full(len(angles), d_inter), rotation_angle(turned), angles], axis=1)


def correct_rotation(traj, target_points, mean_relative_angle: float, fraction: float = 0.25, *, up=UP) -> np.ndarray:
    """Blend the relative-orientation error out over the final ``fraction`` of timesteps (4.4).

    δ = ``mean_relative_angle`` − θ_rel(traj). Over the last ceil(fraction·T) frames the
    moving cloud is rotated about its own centroid by w(t)·δ, w rising linearly to 1 at the
    final frame, about the axis normal to the moving and target axes (so the rotation
    changes θ_rel and nothing else). Earlier frames are untouched; at the final frame
    θ_rel equals ``mean_relative_angle`` (radians).
    """
    trk = _checks.track(traj, "traj", min_points=3)
    tgt = _checks.points(target_points, "target_points", min_points=3)
    if not (0.0 < fraction <= 1.0):
        raise GeometryError(f"fraction: expected a value in (0, 1], got {fraction}")
    if not np.isfinite(mean_relative_angle) or not (0.0 <= mean_relative_angle <= math.pi):
        raise GeometryError(f"mean_relative_angle: expected radians in [0, pi], got {mean_relative_angle}")
    up = np.asarray(up, dtype=np.float64)
    _, theta, normal = _correction_geometry(trk, tgt, up)
    delta = mean_relative_angle - theta
    out = trk.copy()
    if abs(delta) < 1e-12:
        return out
    n_frames = trk.shape[0]
    n_corr = max(1, math.ceil(fraction * n_frames))
    start = n_frames - n_corr
    # frame start + i - 1 turns by delta * i / n_corr, i = 1 .. n_corr
    Rt = _rotations_about(normal, delta * np.arange(1, n_corr + 1) / n_corr)
    centroid = trk[start:].mean(axis=1, keepdims=True)
    out[start:] = np.einsum("tnj,tij->tni", trk[start:] - centroid, Rt) + centroid
    return out
