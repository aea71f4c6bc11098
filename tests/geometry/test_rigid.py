import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lerobot_particle.geometry import (
    GeometryError,
    apply_poses,
    kabsch_umeyama,
    lift_over,
    pca_pose,
    poses_from_track,
    remove_spin,
    rotation_angle,
    synthetic_pour,
)


def random_rigid(rng):
    return Rotation.random(random_state=rng.integers(1 << 31)).as_matrix(), rng.normal(size=3)


def test_kabsch_recovers_a_random_rigid_transform_exactly(rng):
    for _ in range(20):
        src = rng.normal(size=(30, 3))
        R, t = random_rigid(rng)
        R_est, t_est = kabsch_umeyama(src, src @ R.T + t)
        np.testing.assert_allclose(R_est, R, atol=1e-10)
        np.testing.assert_allclose(t_est, t, atol=1e-10)


def test_kabsch_is_close_under_noise(rng):
    src = rng.normal(size=(200, 3)) * 0.1
    R, t = random_rigid(rng)
    dst = src @ R.T + t + rng.normal(scale=1e-3, size=src.shape)
    R_est, t_est = kabsch_umeyama(src, dst)
    assert math.degrees(rotation_angle(R_est.T @ R)) < 0.5
    assert np.linalg.norm(t_est - t) < 2e-3


def test_kabsch_never_returns_a_reflection(rng):
    src = rng.normal(size=(20, 3))
    mirrored = src * np.array([-1.0, 1.0, 1.0])
    R, _ = kabsch_umeyama(src, mirrored)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)


def test_kabsch_with_scale(rng):
    src = rng.normal(size=(20, 3))
    R, t = random_rigid(rng)
    R_est, t_est, s = kabsch_umeyama(src, 1.7 * src @ R.T + t, with_scale=True)
    assert s == pytest.approx(1.7)
    np.testing.assert_allclose(R_est, R, atol=1e-10)


@pytest.mark.parametrize(
    "src, match",
    [
        (np.zeros((5, 3)), "collinear"),
        (np.outer(np.arange(5.0), [1.0, 2.0, 3.0]), "collinear"),
        (np.ones((2, 3)), "at least 3"),
    ],
)
def test_kabsch_rejects_degenerate_sources(src, match):
    with pytest.raises(GeometryError, match=match):
        kabsch_umeyama(src, src)


def test_kabsch_rejects_mismatched_shapes(rng):
    with pytest.raises(GeometryError, match="correspond"):
        kabsch_umeyama(rng.normal(size=(5, 3)), rng.normal(size=(6, 3)))


def test_pca_pose_is_a_proper_rotation_with_the_sign_rule(rng):
    pts = rng.normal(size=(100, 3)) * np.array([0.1, 0.03, 0.01])
    pose = pca_pose(pts @ random_rigid(rng)[0].T)
    R = pose[:3, :3]
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert R[0, 0] > 0 and R[0, 1] > 0  # first element of the first two axes is positive


def test_pca_pose_first_axis_is_the_elongation(rng):
    pts = rng.normal(size=(200, 3)) * np.array([0.01, 0.01, 0.2])
    pose = pca_pose(pts + np.array([1.0, 2.0, 3.0]))
    assert abs(pose[2, 0]) > 0.99
    np.testing.assert_allclose(pose[:3, 3], pts.mean(axis=0) + [1.0, 2.0, 3.0])


def test_pca_pose_is_equivariant_to_translation(rng):
    pts = rng.normal(size=(50, 3)) * np.array([0.1, 0.05, 0.02])
    a, b = pca_pose(pts), pca_pose(pts + 5.0)
    np.testing.assert_allclose(a[:3, :3], b[:3, :3], atol=1e-10)
    np.testing.assert_allclose(b[:3, 3] - a[:3, 3], 5.0)


def test_pca_pose_rejects_collinear_points():
    with pytest.raises(GeometryError, match="collinear"):
        pca_pose(np.outer(np.linspace(0, 1, 10), [0.0, 0.0, 1.0]))


def test_poses_from_track_round_trips_through_apply_poses():
    track, _ = synthetic_pour(np.random.default_rng(4), T=50, n_bottle=40)
    poses = poses_from_track(track)
    assert poses.shape == (50, 4, 4)
    np.testing.assert_allclose(apply_poses(track[0], poses), track, atol=1e-10)
    # translation follows the centroid, rotation ends at the pour's tilt
    np.testing.assert_allclose(poses[:, :3, 3], track.mean(axis=1), atol=1e-10)
    tilt = math.degrees(rotation_angle(poses[-1, :3, :3] @ poses[0, :3, :3].T))
    assert 115.0 < tilt < 150.0


def test_apply_poses_rejects_bad_poses(rng):
    with pytest.raises(GeometryError, match=r"\(T, 4, 4\)"):
        apply_poses(rng.normal(size=(5, 3)), np.eye(4))


def test_retime_poses_limits_every_step_and_keeps_the_ends():
    from lerobot_particle.geometry import retime_poses

    track, _ = synthetic_pour(np.random.default_rng(5), T=30, n_bottle=20)  # a fast pour: ~5 deg per frame
    poses = poses_from_track(track)
    out = retime_poses(poses, math.radians(2.0), 0.005)
    assert len(out) > len(poses)
    np.testing.assert_allclose(out[0], poses[0], atol=1e-9)
    np.testing.assert_allclose(out[-1], poses[-1], atol=1e-9)
    steps = [rotation_angle(out[t, :3, :3] @ out[t - 1, :3, :3].T) for t in range(1, len(out))]
    assert max(steps) <= math.radians(2.0) + 1e-6
    assert np.linalg.norm(np.diff(out[:, :3, 3], axis=0), axis=1).max() <= 0.005 + 1e-9
    slow = retime_poses(poses, math.radians(90.0), 1.0)  # limits never reached: unchanged
    np.testing.assert_allclose(slow, poses, atol=1e-9)


def test_retime_poses_rejects_bad_limits():
    from lerobot_particle.geometry import retime_poses

    with pytest.raises(GeometryError, match="positive"):
        retime_poses(np.stack([np.eye(4)] * 3), 0.0, 0.01)


def test_anchor_start_starts_on_the_offset_and_joins_the_poses():
    from lerobot_particle.geometry import anchor_start

    P = np.repeat(np.eye(4)[None], 21, axis=0)
    P[:, 0, 3] = np.linspace(0.0, 0.2, 21)
    offset = np.array([0.03, -0.01, 0.0])
    A = anchor_start(P, offset, 0.5)
    np.testing.assert_allclose(A[0, :3, 3], P[0, :3, 3] + offset)
    np.testing.assert_allclose(A[10:], P[10:])  # joined after half the steps
    np.testing.assert_allclose(A[:, :3, :3], P[:, :3, :3])  # rotations untouched
    dist = np.linalg.norm(A[:, :3, 3] - P[:, :3, 3], axis=1)
    assert np.all(np.diff(dist) <= 1e-12)  # the offset only shrinks
    np.testing.assert_allclose(anchor_start(P, offset, 0.0)[:, :3, 3], P[:, :3, 3] + offset)


def test_anchor_start_rejects_bad_input():
    from lerobot_particle.geometry import anchor_start

    P = np.repeat(np.eye(4)[None], 5, axis=0)
    with pytest.raises(GeometryError, match="fraction"):
        anchor_start(P, np.zeros(3), 1.5)
    with pytest.raises(GeometryError, match="offset_m"):
        anchor_start(P, np.zeros(2), 0.5)


def test_vertical_axis_from_the_visible_half_of_a_cylinder(rng):
    from lerobot_particle.geometry import vertical_axis_xy

    theta = rng.uniform(-np.pi / 2, np.pi / 2, 80)  # the half facing a camera on +x
    pts = np.stack([0.31 + 0.0175 * np.cos(theta), -0.2 + 0.0175 * np.sin(theta), rng.uniform(0, 0.2, 80)], axis=1)
    pts += rng.normal(0, 0.001, pts.shape)
    centre, radius = vertical_axis_xy(pts)
    assert np.linalg.norm(centre - [0.31, -0.2]) < 0.003 and radius == pytest.approx(0.0175, abs=0.003)
    assert np.linalg.norm(pts[:, :2].mean(axis=0) - [0.31, -0.2]) > 0.008  # the centroid is off the axis
    with pytest.raises(GeometryError, match="circle"):
        vertical_axis_xy(np.stack([np.linspace(0, 1, 10), np.zeros(10), np.zeros(10)], axis=1))


def test_spin_about_axis_keeps_the_axis_on_its_path_and_spins_about_it():
    from lerobot_particle.geometry import spin_about_axis

    K = 30
    D = np.repeat(np.eye(4)[None], K, axis=0)
    D[:, :3, :3] = Rotation.from_rotvec(np.outer(np.linspace(0, 2.0, K), [1.0, 0, 0])).as_matrix()
    D[:, :3, 3] = np.outer(np.linspace(0, 1, K), [0.1, -0.2, 0.05])
    c = np.array([0.3, 0.2])
    S = spin_about_axis(D, c, np.pi / 2, 0.5)
    for z in (0.0, 0.15):
        p = np.array([c[0], c[1], z, 1.0])
        np.testing.assert_allclose(S @ p, D @ p, atol=1e-12)  # the axis follows the same path
    rel = np.linalg.inv(D) @ S
    angles = Rotation.from_matrix(rel[:, :3, :3]).as_rotvec()
    np.testing.assert_allclose(angles[:, :2], 0.0, atol=1e-12)  # a spin about the vertical only
    assert angles[0, 2] == pytest.approx(0.0) and np.allclose(angles[K // 2:, 2], np.pi / 2)
    assert np.all(np.diff(angles[:, 2]) >= -1e-12)


def test_poses_from_track_references_agree_on_rigid_tracks_and_differ_under_jitter(rng):
    track, _ = synthetic_pour(rng, n_bottle=25)
    chained, direct = poses_from_track(track), poses_from_track(track, "first")
    np.testing.assert_allclose(chained, direct, atol=1e-8)  # a rigid track: the same poses
    noisy = track + rng.normal(0, 0.003, track.shape)  # a generated cloud is not rigid
    err = lambda P: rotation_angle(P[-1, :3, :3] @ poses_from_track(track)[-1, :3, :3].T)  # noqa: E731
    assert err(poses_from_track(noisy, "first")) < err(poses_from_track(noisy))  # no accumulated drift
    with pytest.raises(GeometryError, match="reference"):
        poses_from_track(track, "last")


def _pose(R, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def test_remove_spin_keeps_the_swing_and_drops_the_twist(rng):
    R0 = Rotation.random(random_state=1).as_matrix()  # any first pose (a PCA frame)
    up = np.array([0.0, 0.0, 1.0])
    swings = [Rotation.from_rotvec(np.radians(a) * np.array([1.0, 0.3, 0.0]) / np.hypot(1, 0.3)) for a in (0, 40, 90, 135)]
    twists = [Rotation.from_rotvec(np.radians(a) * up) for a in (0, 25, -70, 170)]
    poses = np.stack([_pose((s * t).as_matrix() @ R0, rng.normal(size=3)) for s, t in zip(swings, twists)])
    out = remove_spin(poses)
    for k, s in enumerate(swings):
        np.testing.assert_allclose(out[k, :3, :3], s.as_matrix() @ R0, atol=1e-9)  # the twist is gone
        np.testing.assert_allclose(out[k, :3, 3], poses[k, :3, 3])  # translations unchanged
        rel, rel_out = poses[k, :3, :3] @ R0.T, out[k, :3, :3] @ R0.T
        np.testing.assert_allclose(rel_out @ up, rel @ up, atol=1e-9)  # the axis moves exactly as before
        assert np.linalg.det(out[k, :3, :3]) == pytest.approx(1.0)
    np.testing.assert_allclose(remove_spin(out), out, atol=1e-9)  # idempotent


def test_remove_spin_about_another_axis_and_bad_input():
    axis = np.array([1.0, 0.0, 0.0])
    spin = Rotation.from_rotvec([0.8, 0.0, 0.0]).as_matrix()  # a pure twist about x
    poses = np.stack([np.eye(4), _pose(spin, [0.1, 0.0, 0.0])])
    np.testing.assert_allclose(remove_spin(poses, axis)[1, :3, :3], np.eye(3), atol=1e-12)
    half_turn = Rotation.from_rotvec([0.0, math.pi, 0.0]).as_matrix()  # normal to the axis: no twist part
    np.testing.assert_allclose(remove_spin(np.stack([np.eye(4), _pose(half_turn, [0, 0, 0])]), axis)[1, :3, :3],
                               half_turn, atol=1e-9)
    with pytest.raises(GeometryError, match=r"\(T, 4, 4\)"):
        remove_spin(np.eye(4))
    with pytest.raises(GeometryError, match="non-zero 3-vector"):
        remove_spin(poses, (0.0, 0.0, 0.0))


def _tilting(K=41, onset=20, per_step_deg=6.0):
    """Displacements that translate along x, then tilt about y from step ``onset`` on."""
    D = np.repeat(np.eye(4)[None], K, axis=0)
    D[:, 0, 3] = np.linspace(0.0, 0.2, K)
    angles = np.radians(np.clip(np.arange(K) - onset + 1, 0, None) * per_step_deg)
    D[:, :3, :3] = Rotation.from_rotvec(np.outer(angles, [0.0, 1.0, 0.0])).as_matrix()
    return D


def test_lift_over_raises_the_path_before_the_tilt_and_leaves_the_tilt_alone():
    D = _tilting()
    # the first step turned more than 20 deg: 6, 12, 18, 24 deg at steps 20..23
    L = lift_over(D, 0.05, np.radians(20.0))
    onset = 23
    np.testing.assert_array_equal(L[:, :3, :3], D[:, :3, :3])  # rotations untouched
    np.testing.assert_array_equal(L[:, :2, 3], D[:, :2, 3])  # and the horizontal path
    lift = L[:, 2, 3] - D[:, 2, 3]
    assert lift[0] == 0.0 and np.all(lift[onset:] == 0.0)  # starts and ends at the path's own height
    np.testing.assert_allclose(lift[round(0.3 * onset):round(0.7 * onset) + 1], 0.05)  # the plateau
    assert np.all(lift >= 0.0) and np.all(lift <= 0.05 + 1e-12)
    np.testing.assert_array_equal(lift_over(D, 0.0, np.radians(20.0)), D)


def test_lift_over_a_path_that_never_tilts_is_back_down_at_its_end():
    D = _tilting(K=30, onset=100)
    L = lift_over(D, 0.08, np.radians(30.0))
    assert L[0, 2, 3] == 0.0 and L[-1, 2, 3] == 0.0 and L[15, 2, 3] == pytest.approx(0.08)


@pytest.mark.parametrize("bad", [np.eye(4)[None], np.full((3, 4, 4), np.nan), np.zeros((3, 3, 3))])
def test_lift_over_names_a_bad_path(bad):
    with pytest.raises(GeometryError, match="displacements"):
        lift_over(bad, 0.05, 0.5)


def test_cylinder_rings_lie_on_the_cylinder_in_even_rings():
    from lerobot_particle.geometry import cylinder_rings

    P = cylinder_rings([0.4, -0.1], 0.035, 0.02, 0.14, rings=4, per_ring=12)
    assert P.shape == (48, 3)
    np.testing.assert_allclose(np.linalg.norm(P[:, :2] - [0.4, -0.1], axis=1), 0.035)
    np.testing.assert_allclose(np.unique(np.round(P[:, 2], 9)), [0.02, 0.06, 0.10, 0.14])
    np.testing.assert_allclose(P[:, :2].mean(axis=0), [0.4, -0.1], atol=1e-12)  # each ring all the way round
    for bad in (dict(radius_m=0.0), dict(z_low_m=0.2), dict(rings=1), dict(centre_xy_m=[np.nan, 0.0])):
        args = dict(centre_xy_m=[0.0, 0.0], radius_m=0.03, z_low_m=0.0, z_high_m=0.1) | bad
        with pytest.raises(GeometryError, match="cylinder_rings"):
            cylinder_rings(**args)
