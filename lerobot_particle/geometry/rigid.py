"""Rigid poses from particle tracks (thesis 4.3.2): PCA initial pose + Kabsch-Umeyama steps.

Poses are 4x4 homogeneous transforms ``T_world_object`` (metres); rotations are 3x3.
"""

from __future__ import annotations

import numpy as np

from . import _checks
from .errors import GeometryError


def rotation_angle(R) -> float | np.ndarray:
    """Geodesic angle (radians, in [0, pi]) of a rotation matrix (3, 3) or a stack (..., 3, 3)."""
    R = np.asarray(R, dtype=np.float64)
    cos = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


def axis_angle_matrix(axis, angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) about unit ``axis`` by ``angle`` radians (Rodrigues)."""
    axis = np.asarray(axis, dtype=np.float64)
    norm = np.linalg.norm(axis)
    if not np.isfinite(norm) or norm < 1e-12:
        raise GeometryError(f"axis: expected a non-zero finite 3-vector, got {axis}")
    x, y, z = axis / norm
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def principal_axes(points) -> tuple[np.ndarray, np.ndarray]:
    """Centroid (3,) and principal axes (3, 3) as columns, by decreasing variance, unsigned."""
    pts = _checks.points(points, "points", min_points=3)
    centroid = pts.mean(axis=0)
    if _checks.spread_rank(pts) < 2:
        raise GeometryError(
            "points: coincident or collinear cloud; its principal axes (and so its orientation) "
            "are undefined; give at least 3 non-collinear points"
        )
    _, _, vt = np.linalg.svd(pts - centroid, full_matrices=False)
    return centroid, vt.T


def pca_pose(points) -> np.ndarray:
    """Initial object pose (4, 4) from PCA (thesis 4.3.2).

    Position: the centroid. Orientation: columns are the principal axes by decreasing
    variance. Sign rule of the thesis: the first element of the first and second axes is
    made positive; the third axis is their cross product, so the frame is right-handed
    (a proper rotation). Raises :class:`GeometryError` for fewer than 3 points or a
    collinear/coincident cloud.
    """
    centroid, axes = principal_axes(points)
    e1, e2 = axes[:, 0].copy(), axes[:, 1].copy()
    if e1[0] < 0:
        e1 = -e1
    if e2[0] < 0:
        e2 = -e2
    e3 = np.cross(e1, e2)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([e1, e2, e3], axis=1)
    pose[:3, 3] = centroid
    return pose


def kabsch_umeyama(src, dst, *, with_scale: bool = False):
    """Least-squares rigid transform with ``dst ≈ R @ src + t`` (Kabsch-Umeyama, thesis [55]).

    ``src`` and ``dst`` are corresponding (N, 3) clouds. Returns ``(R, t)``, or
    ``(R, t, s)`` with ``dst ≈ s R src + t`` when ``with_scale``. A reflection guard keeps
    det(R) = +1 even for mirrored inputs. Raises :class:`GeometryError` for mismatched
    shapes, fewer than 3 points, or a collinear/coincident ``src`` (rotation undefined).
    """
    a = _checks.points(src, "src", min_points=3)
    b = _checks.points(dst, "dst", min_points=3)
    if a.shape != b.shape:
        raise GeometryError(f"src and dst must correspond point for point; got shapes {a.shape} and {b.shape}")
    if _checks.spread_rank(a) < 2:
        raise GeometryError("src: coincident or collinear points; the rotation about them is undefined")
    mu_a, mu_b = a.mean(axis=0), b.mean(axis=0)
    A, B = a - mu_a, b - mu_b
    H = B.T @ A / len(a)  # cross-covariance, dst x src
    U, S, Vt = np.linalg.svd(H)
    D = np.eye(3)
    D[2, 2] = np.sign(np.linalg.det(U @ Vt)) or 1.0
    R = U @ D @ Vt
    if with_scale:
        var_a = (A**2).sum() / len(a)
        s = float(np.trace(np.diag(S) @ D) / var_a)
        return R, mu_b - s * R @ mu_a, s
    return R, mu_b - R @ mu_a


def kabsch_batch(src, dst) -> tuple[np.ndarray, np.ndarray]:
    """:func:`kabsch_umeyama` for B pairs at once: (B, N, 3) each -> R (B, 3, 3), t (B, 3).

    Same guards: every source cloud must have at least 3 non-collinear points.
    """
    a = np.asarray(src, dtype=np.float64)
    b = np.asarray(dst, dtype=np.float64)
    if a.ndim != 3 or a.shape != b.shape or a.shape[-1] != 3 or a.shape[1] < 3 or a.shape[0] == 0:
        raise GeometryError(f"src, dst: expected matching (B, N >= 3, 3) arrays, got {a.shape} and {b.shape}")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise GeometryError("src, dst: non-finite values (NaN or inf)")
    mu_a, mu_b = a.mean(axis=1, keepdims=True), b.mean(axis=1, keepdims=True)
    A, B = a - mu_a, b - mu_b
    spread = np.linalg.eigvalsh(np.einsum("bni,bnj->bij", A, A))  # ascending
    scale = np.maximum(np.abs(a).max(axis=(1, 2)), 1.0) ** 2
    if np.any(spread[:, 1] <= 1e-18 * scale * a.shape[1]):
        bad = int(np.flatnonzero(spread[:, 1] <= 1e-18 * scale * a.shape[1])[0])
        raise GeometryError(f"src[{bad}]: coincident or collinear points; the rotation about them is undefined")
    H = np.einsum("bni,bnj->bij", B, A)
    U, _, Vt = np.linalg.svd(H)
    D = np.ones((len(a), 3))
    D[:, 2] = np.where(np.linalg.det(U @ Vt) < 0, -1.0, 1.0)
    R = (U * D[:, None, :]) @ Vt
    t = mu_b[:, 0] - np.einsum("bij,bj->bi", R, mu_a[:, 0])
    return R, t


def poses_from_track(track, reference: str = "previous") -> np.ndarray:
    """Object poses (T, 4, 4) along a particle track (T, N, 3) (thesis 4.3.2).

    Frame 0 from :func:`pca_pose`. ``reference="previous"`` (the thesis): each later pose is
    the previous one composed with the Kabsch-Umeyama transform between consecutive clouds,
    ``T_t = D_t @ T_{t-1}`` with ``x_t ≈ D_t x_{t-1}``. ``reference="first"``: each pose from
    the transform between frame 0 and frame t, ``T_t = D_{0→t} @ T_0``, so per-step errors of
    a generated (not rigid) cloud do not accumulate along the track. The translation follows
    the centroid displacement either way.
    """
    trk = _checks.track(track, "track", min_points=3)
    if reference not in ("previous", "first"):
        raise GeometryError(f"reference: expected 'previous' (the thesis' chained Kabsch) or 'first', got {reference!r}")
    poses = np.empty((trk.shape[0], 4, 4))
    poses[0] = pca_pose(trk[0])
    if trk.shape[0] > 1:
        src = trk[:-1] if reference == "previous" else np.repeat(trk[:1], trk.shape[0] - 1, axis=0)
        R, d = kabsch_batch(src, trk[1:])
        steps = np.zeros((len(R), 4, 4))
        steps[:, :3, :3], steps[:, :3, 3], steps[:, 3, 3] = R, d, 1.0
        if reference == "first":
            poses[1:] = steps @ poses[0]
        else:
            for t in range(1, trk.shape[0]):
                poses[t] = steps[t - 1] @ poses[t - 1]
    return poses


def apply_poses(points, poses) -> np.ndarray:
    """Move a cloud (N, 3), given at ``poses[0]``, through every pose: (T, N, 3).

    ``x_t = T_t T_0^{-1} x_0``; the inverse of :func:`poses_from_track` for rigid tracks.
    """
    pts = _checks.points(points, "points")
    P = np.asarray(poses, dtype=np.float64)
    if P.ndim != 3 or P.shape[1:] != (4, 4) or P.shape[0] == 0:
        raise GeometryError(f"poses: expected shape (T, 4, 4), got {P.shape}")
    if not np.all(np.isfinite(P)):
        raise GeometryError("poses: non-finite values")
    rel = P @ np.linalg.inv(P[0])  # (T, 4, 4)
    return np.einsum("tij,nj->tni", rel[:, :3, :3], pts) + rel[:, None, :3, 3]


def min_jerk(tau) -> np.ndarray:
    """The minimum-jerk ramp 10 τ³ − 15 τ⁴ + 6 τ⁵ of τ ∈ [0, 1]: 0 → 1 with zero velocity and
    acceleration at both ends."""
    tau = np.asarray(tau, dtype=np.float64)
    return tau ** 3 * (10 - 15 * tau + 6 * tau ** 2)


def anchor_start(poses, offset_m, fraction: float) -> np.ndarray:
    """Poses (T, 4, 4) that start ``offset_m`` (3,) away from ``poses`` and join them after
    ``fraction`` of the steps: ``p_t + (1 - s_t) offset``, s a minimum-jerk ramp 0 -> 1.

    A generated track's first frame need not sit exactly on the observed object. Executing it
    relative to the observed start keeps that offset to the end (the pour lands off by it);
    anchoring executes the generated motion relative to the target object instead, the
    offset fading out while the object is carried (before the tilt). ``fraction`` = 0
    returns the generated poses shifted by the full offset (purely relative execution).
    """
    P = np.asarray(poses, dtype=np.float64)
    off = np.asarray(offset_m, dtype=np.float64)
    if P.ndim != 3 or P.shape[1:] != (4, 4) or len(P) < 2 or not np.all(np.isfinite(P)):
        raise GeometryError(f"poses: expected a finite (T >= 2, 4, 4) sequence, got shape {P.shape}")
    if off.shape != (3,) or not np.all(np.isfinite(off)):
        raise GeometryError(f"offset_m: expected a finite 3-vector (metres), got {off!r}")
    if not 0.0 <= fraction <= 1.0:
        raise GeometryError(f"fraction must be in [0, 1], got {fraction!r}")
    out = P.copy()
    if fraction == 0.0:
        out[:, :3, 3] += off
        return out
    tau = np.clip(np.arange(len(P)) / (fraction * (len(P) - 1)), 0.0, 1.0)
    s = min_jerk(tau)
    out[:, :3, 3] += (1.0 - s)[:, None] * off
    return out


def vertical_axis_xy(points) -> tuple[np.ndarray, float]:
    """Centre (x, y) (metres) and radius of the vertical symmetry axis of an upright,
    round object from points on its surface (N, 3): a least-squares circle fit (Kasa) in the
    horizontal plane. A camera sees only the near half of a bottle, so the cloud's centroid
    lies off the axis by ~2/pi of the radius; the fitted circle does not.
    """
    pts = _checks.points(points, "points", min_points=3)
    x, y = pts[:, 0], pts[:, 1]
    A = np.stack([2 * x, 2 * y, np.ones_like(x)], axis=1)
    b = x * x + y * y
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    cx, cy, c = sol
    r2 = c + cx * cx + cy * cy
    if not np.isfinite(r2) or r2 <= 0 or np.linalg.matrix_rank(A) < 3:
        raise GeometryError("points: no circle fits their horizontal projection (collinear or coincident points)")
    return np.array([cx, cy]), float(np.sqrt(r2))


def cylinder_rings(centre_xy_m, radius_m: float, z_low_m: float, z_high_m: float, rings: int = 4,
                   per_ring: int = 12) -> np.ndarray:
    """Points (rings * per_ring, 3) on an upright cylinder (metres): ``rings`` horizontal circles
    of ``radius_m`` about the vertical axis through ``centre_xy_m``, evenly from ``z_low_m`` to
    ``z_high_m``, ``per_ring`` points each (a held bottle's body as the clearance check sees it)."""
    c = np.asarray(centre_xy_m, dtype=np.float64).reshape(-1)
    if c.shape != (2,) or not np.all(np.isfinite(c)) or not (np.isfinite(radius_m) and radius_m > 0.0) \
            or not (np.isfinite(z_low_m) and np.isfinite(z_high_m) and z_low_m <= z_high_m) or rings < 2 or per_ring < 3:
        raise GeometryError(f"cylinder_rings: expected a finite centre (2,), radius_m > 0, z_low_m <= z_high_m, rings "
                            f">= 2, per_ring >= 3; got {c.tolist()}, {radius_m!r}, {z_low_m!r}, {z_high_m!r}, {rings!r}, "
                            f"{per_ring!r}")
    a = np.linspace(0.0, 2.0 * np.pi, per_ring, endpoint=False)
    xy = c + radius_m * np.stack([np.cos(a), np.sin(a)], axis=1)
    return np.concatenate([np.column_stack([xy, np.full(per_ring, z)]) for z in np.linspace(z_low_m, z_high_m, rings)])


def spin_about_axis(displacements, axis_xy_m, angle_rad: float, fraction: float) -> np.ndarray:
    """Displacements (K, 4, 4) that also spin the object about its own vertical axis (through
    ``axis_xy_m`` at the first frame) by ``angle_rad``, ramped in over ``fraction`` of the
    steps: ``D'_t = D_t Y(s_t angle)``. For an object symmetric about that axis (a bottle) the
    surface follows the same path; only where it is held changes (the choice a person makes
    when grasping it from one side or the other).
    """
    D = np.asarray(displacements, dtype=np.float64)
    if D.ndim != 3 or D.shape[1:] != (4, 4) or len(D) < 2 or not np.all(np.isfinite(D)):
        raise GeometryError(f"displacements: expected a finite (K >= 2, 4, 4) sequence, got shape {D.shape}")
    if not 0.0 < fraction <= 1.0:
        raise GeometryError(f"fraction must be in (0, 1], got {fraction!r}")
    c = np.array([axis_xy_m[0], axis_xy_m[1], 0.0])
    tau = np.clip(np.arange(len(D)) / (fraction * (len(D) - 1)), 0.0, 1.0)
    a = angle_rad * tau ** 3 * (10 - 15 * tau + 6 * tau ** 2)
    Y = np.zeros_like(D)
    Y[:, 0, 0], Y[:, 0, 1], Y[:, 1, 0], Y[:, 1, 1] = np.cos(a), -np.sin(a), np.sin(a), np.cos(a)
    Y[:, 2, 2] = Y[:, 3, 3] = 1.0
    Y[:, :3, 3] = c - np.einsum("kij,j->ki", Y[:, :3, :3], c)
    return D @ Y


def lift_over(displacements, height_m: float, until_tilt_rad: float) -> np.ndarray:
    """Displacements (K, 4, 4) raised by up to ``height_m`` (world z) before the object tilts:
    ``D'_t = Z(b_t h) D_t``, with b rising (minimum jerk) over the first 30 % of the steps before
    the first one turned more than ``until_tilt_rad`` from the start (all K when none is), holding
    at 1, and back to 0 by that step. The carried object passes higher over what stands between
    it and the target (the detour a person makes around a cup's rim); the pour itself, from the
    tilt on, is the same."""
    D = np.asarray(displacements, dtype=np.float64)
    if D.ndim != 3 or D.shape[1:] != (4, 4) or len(D) < 2 or not np.all(np.isfinite(D)):
        raise GeometryError(f"displacements: expected a finite (K >= 2, 4, 4) sequence, got shape {D.shape}")
    cos = np.clip(0.5 * (np.trace(D[:, :3, :3], axis1=1, axis2=2) - 1.0), -1.0, 1.0)
    turned = np.nonzero(np.arccos(cos) > until_tilt_rad)[0]
    onset = int(turned[0]) if len(turned) else len(D) - 1
    t = np.arange(len(D)) / max(onset, 1)
    bump = np.where(t < 0.5, min_jerk(np.clip(t / 0.3, 0.0, 1.0)), min_jerk(np.clip((1.0 - t) / 0.3, 0.0, 1.0)))
    out = D.copy()
    out[:, 2, 3] += height_m * bump
    return out


def resample_poses(poses, count: int) -> np.ndarray:
    """The pose sequence (T, 4, 4) resampled to ``count`` >= 2 poses evenly in time (rotations
    slerped, translations interpolated linearly); the first and last poses are kept."""
    from scipy.spatial.transform import Rotation, Slerp

    P = np.asarray(poses, dtype=np.float64)
    if P.ndim != 3 or P.shape[1:] != (4, 4) or len(P) < 2 or not np.all(np.isfinite(P)):
        raise GeometryError(f"poses: expected a finite (T >= 2, 4, 4) sequence, got shape {P.shape}")
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 2:
        raise GeometryError(f"resample_poses: count must be an int >= 2, got {count!r}")
    s = np.arange(len(P), dtype=np.float64)
    samples = np.linspace(0.0, len(P) - 1, int(count))
    out = np.tile(np.eye(4), (int(count), 1, 1))
    out[:, :3, :3] = Slerp(s, Rotation.from_matrix(P[:, :3, :3]))(samples).as_matrix()
    for k in range(3):
        out[:, k, 3] = np.interp(samples, s, P[:, k, 3])
    return out


def retime_poses(poses, max_rotation_step_rad: float, max_translation_step_m: float) -> np.ndarray:
    """Resample a pose sequence (T, 4, 4) so no step turns more than ``max_rotation_step_rad``
    or moves more than ``max_translation_step_m``: slow where the motion is fast, unchanged
    where it is slow (a velocity-limited retiming, for controllers that execute one pose per
    control step). Rotations are slerped, translations interpolated linearly; the first and
    last poses are kept. Returns (K, 4, 4) with K >= T.
    """
    from scipy.spatial.transform import Rotation, Slerp

    P = np.asarray(poses, dtype=np.float64)
    if P.ndim != 3 or P.shape[1:] != (4, 4) or len(P) < 2 or not np.all(np.isfinite(P)):
        raise GeometryError(f"poses: expected a finite (T >= 2, 4, 4) sequence, got shape {P.shape}")
    if not (max_rotation_step_rad > 0 and max_translation_step_m > 0):
        raise GeometryError("retime_poses: the step limits must be positive (radians, metres)")
    rot = rotation_angle(np.einsum("tij,tkj->tik", P[1:, :3, :3], P[:-1, :3, :3]))
    trans = np.linalg.norm(np.diff(P[:, :3, 3], axis=0), axis=1)
    effort = np.maximum(1.0, np.maximum(rot / max_rotation_step_rad, trans / max_translation_step_m))
    s = np.concatenate([[0.0], np.cumsum(effort)])  # one unit of s = one control step
    samples = np.linspace(0.0, s[-1], int(np.ceil(s[-1] - 1e-9)) + 1)
    out = np.tile(np.eye(4), (len(samples), 1, 1))
    out[:, :3, :3] = Slerp(s, Rotation.from_matrix(P[:, :3, :3]))(samples).as_matrix()
    for k in range(3):
        out[:, k, 3] = np.interp(samples, s, P[:, k, 3])
    return out


def round_object_axis(points, top_quantile: float = 0.95) -> tuple[np.ndarray, np.ndarray, float]:
    """The symmetry axis of a round, roughly upright object (a bottle) from points on its
    visible surface (N >= 8, 3), metres: ``(point, direction, top_z)``.

    Circles are fitted (:func:`vertical_axis_xy`) to the lower and the upper half of the
    points by height; the axis runs through their centres (``direction`` a unit vector,
    pointing up) and ``point`` is where it crosses the points' mean height. ``top_z`` is the
    ``top_quantile`` of the heights (the opening, robust to a few stray points). A camera sees
    only the near half of the object; circle fits are not biased by that, centroids are.
    """
    pts = _checks.points(points, "points", min_points=8)
    order = np.argsort(pts[:, 2], kind="stable")
    low, high = pts[order[: len(pts) // 2]], pts[order[len(pts) // 2:]]
    c_low, _ = vertical_axis_xy(low)
    c_high, _ = vertical_axis_xy(high)
    z_low, z_high = float(low[:, 2].mean()), float(high[:, 2].mean())
    if z_high - z_low < 1e-6:
        raise GeometryError("points: no height spread; the axis of a flat cloud is undefined")
    direction = np.array([*(c_high - c_low), z_high - z_low])
    direction /= np.linalg.norm(direction)
    z_mid = float(pts[:, 2].mean())
    s = (z_mid - z_low) / (z_high - z_low)
    point = np.array([*(c_low + s * (c_high - c_low)), z_mid])
    return point, direction, float(np.quantile(pts[:, 2], top_quantile))


def remove_spin(poses, axis=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Poses (T, 4, 4) whose rotation since the first pose keeps only its *swing*: the part
    that moves the object's ``axis`` (a unit vector in the poses' frame, the object's own axis
    at the first pose: vertical for an upright bottle), without the *twist* about that axis
    (swing-twist decomposition, ``R_t R_0ᵀ = R_swing R_twist``). For an object symmetric
    about the axis the twist changes no surface point's path, only where a hand holds it:
    Kabsch on generated, not quite rigid clouds reads tens of degrees of such spin (thesis
    5.3: the clouds' non-rigidity), which the arm would otherwise follow. The axis moves
    exactly as before, the translations are unchanged, and the spin is left to the planner.
    """
    from scipy.spatial.transform import Rotation

    P = np.asarray(poses, dtype=np.float64)
    if P.ndim != 3 or P.shape[1:] != (4, 4) or len(P) == 0 or not np.all(np.isfinite(P)):
        raise GeometryError(f"poses: expected a finite (T, 4, 4) sequence, got shape {P.shape}")
    u = np.asarray(axis, dtype=np.float64)
    if u.shape != (3,) or not np.all(np.isfinite(u)) or np.linalg.norm(u) < 1e-9:
        raise GeometryError(f"axis: expected a non-zero 3-vector, got {axis!r}")
    u = u / np.linalg.norm(u)
    R0 = P[0, :3, :3]
    q = Rotation.from_matrix(P[:, :3, :3] @ R0.T).as_quat()  # (x, y, z, w)
    twist = np.concatenate([(q[:, :3] @ u)[:, None] * u, q[:, 3:]], axis=1)
    norm = np.linalg.norm(twist, axis=1)
    # a half turn about an axis normal to u has no twist part: the twist is then the identity
    twist = np.where(norm[:, None] > 1e-9, twist / np.maximum(norm, 1e-12)[:, None], [0.0, 0.0, 0.0, 1.0])
    swing = Rotation.from_quat(q) * Rotation.from_quat(twist).inv()
    out = P.copy()
    out[:, :3, :3] = swing.as_matrix() @ R0
    return out


def ransac_rigid(src, dst, *, threshold_m: float, iterations: int = 64, rng: np.random.Generator | None = None):
    """Robust rigid transform ``dst ≈ R src + t`` for correspondences with outliers.

    RANSAC over three-point samples (:func:`kabsch_batch` on ``iterations`` samples at once),
    then :func:`kabsch_umeyama` refitted on the largest consensus set (residual below
    ``threshold_m``, metres) until it stops changing. Returns ``(R, t, inliers (N,) bool)``.
    Raises :class:`GeometryError` for fewer than 3 points or no non-degenerate sample.
    """
    a = _checks.points(src, "src", min_points=3)
    b = _checks.points(dst, "dst", min_points=3)
    if a.shape != b.shape:
        raise GeometryError(f"src and dst must correspond point for point; got shapes {a.shape} and {b.shape}")
    if not (isinstance(threshold_m, (int, float)) and threshold_m > 0):
        raise GeometryError(f"threshold_m: expected a positive distance in metres, got {threshold_m!r}")
    rng = rng if rng is not None else np.random.default_rng(0)
    n = len(a)
    samples = np.stack([rng.choice(n, 3, replace=False) for _ in range(int(iterations))])
    tri = a[samples]
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    samples = samples[area > 1e-8]  # a triangle of at least ~0.1 mm on a side
    if len(samples) == 0:
        raise GeometryError("src: every sample is collinear; the rotation about the points is undefined")
    R, t = kabsch_batch(a[samples], b[samples])
    residual = np.linalg.norm(np.einsum("bij,nj->bni", R, a) + t[:, None, :] - b[None], axis=2)
    best = int(np.argmax((residual < threshold_m).sum(axis=1)))
    inliers = residual[best] < threshold_m
    R, t = R[best], t[best]
    for _ in range(5):
        if inliers.sum() < 3 or _checks.spread_rank(a[inliers]) < 2:
            break
        R, t = kabsch_umeyama(a[inliers], b[inliers])
        refit = np.linalg.norm(a @ R.T + t - b, axis=1) < threshold_m
        if np.array_equal(refit, inliers):
            break
        inliers = refit
    return R, t, inliers
