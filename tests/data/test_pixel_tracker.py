"""The pixel tracker on synthetic RGB-D frames with a known answer (no simulator)."""

import numpy as np
import pytest

from lerobot_particle.data.camera import CameraModel
from lerobot_particle.data.errors import ParticleDataError
from lerobot_particle.data.pixel_tracker import PixelTracker, PixelTrackerConfig, depth_at, track_rgbd
from lerobot_particle.geometry import GeometryError, ransac_rigid

H, W, F = 120, 160, 150.0
CAMERA = CameraModel(K=[[F, 0, (W - 1) / 2], [0, F, (H - 1) / 2], [0, 0, 1]], dist=[], T_world_cam=np.eye(4),
                     width=W, height=H)
PATCH = (30, 40, 60, 60)  # top, left, height, width of the textured object at frame 0 (pixels)


def _texture(seed=0):
    import cv2

    rng = np.random.default_rng(seed)
    noise = rng.random((H // 3, W // 3, 3))
    return (cv2.resize(noise, (W, H), interpolation=cv2.INTER_LINEAR) * 255).astype(np.uint8)


def _frames(shift_px_per_frame=(1.5, 0.5), n=12, object_depth_m=1.0, seed=0):
    """A textured rectangle at ``object_depth_m`` sliding over a plain background at 2 m."""
    tex = _texture(seed)
    top, left, h, w = PATCH
    out = []
    for k in range(n):
        dx, dy = shift_px_per_frame[0] * k, shift_px_per_frame[1] * k
        rgb = np.full((H, W, 3), 90, np.uint8)
        depth = np.full((H, W), 2.0)
        ys, xs = np.mgrid[0:H, 0:W]
        inside = (xs >= left + dx) & (xs < left + dx + w) & (ys >= top + dy) & (ys < top + dy + h)
        src_x = np.clip(np.round(xs - dx).astype(int), 0, W - 1)
        src_y = np.clip(np.round(ys - dy).astype(int), 0, H - 1)
        rgb[inside] = tex[src_y[inside], src_x[inside]]
        depth[inside] = object_depth_m
        out.append((rgb, depth))
    return out


def _mask():
    top, left, h, w = PATCH
    m = np.zeros((H, W), bool)
    m[top:top + h, left:left + w] = True
    return m


def test_a_translating_textured_object_is_tracked_to_its_true_motion():
    shift = (1.0, 1.0)  # whole pixels: the synthetic frames are exact
    tracks, valid, _ = track_rgbd(_frames(shift), {"box": _mask()}, {"box": 50}, CAMERA,
                                  PixelTrackerConfig(reserve_share=0.0))
    assert tracks["box"].shape == (12, 50, 3) and valid["box"].shape == (12, 50)
    assert valid["box"].mean() > 0.8
    motion = tracks["box"] - tracks["box"][0]
    expected = np.array([shift[0] / F, shift[1] / F, 0.0])  # metres per frame at 1 m depth
    for k in range(1, 12):
        ok = valid["box"][k] & valid["box"][0]
        err = np.linalg.norm(motion[k, ok] - k * expected, axis=1)
        assert np.median(err) < 1e-3, (k, np.median(err))


def test_invalid_readings_are_nan_and_particles_off_the_image_are_lost():
    frames = _frames((6.0, 0.0), n=16)  # the box slides out of the image on the right
    tracks, valid, _ = track_rgbd(frames, {"box": _mask()}, {"box": 40}, CAMERA)
    assert np.isnan(tracks["box"][~valid["box"]]).all()
    assert np.isfinite(tracks["box"][valid["box"]]).all()
    assert valid["box"][-1].sum() < valid["box"][1].sum()


def test_particles_that_break_the_rigid_motion_are_rejected():
    frames = _frames((1.0, 0.0), n=6)
    tracker = PixelTracker(CAMERA, PixelTrackerConfig(reserve_share=0.0))
    tracker.start(*frames[0], {"box": _mask()}, {"box": 60})
    # a depth step across the right half: those particles' lifted points jump by 10 cm
    for k, (rgb, depth) in enumerate(frames[1:], start=1):
        depth = depth.copy()
        if k >= 3:
            depth[:, 80:][depth[:, 80:] < 1.5] = 1.10
        points, valid = tracker.step(rgb, depth)["box"]
    right = tracker.seed_pixels["box"][:, 0] + 5 > 82
    assert valid[~right].mean() > 0.8
    assert not valid[right].any()


def test_reserve_particles_are_seeded_on_surface_that_comes_into_view():
    # the box slides right out of the first frame's mask: new surface enters the propagated mask
    frames = [(rgb, np.where(d < 1.5, 0.2, 0.4)) for rgb, d in _frames((2.0, 0.0), n=10)]  # a small box, near
    cfg = PixelTrackerConfig(reserve_share=0.5)
    tracks, valid, tracker = track_rgbd(frames, {"box": _mask()}, {"box": 40}, CAMERA, cfg)
    assert not valid["box"][0, 20:].any() and np.isnan(tracker.seed_pixels["box"][20:]).all()
    late = valid["box"][:, 20:].any(axis=0)
    assert late.sum() > 0
    # a reserve particle's readings follow the box's motion from when it was seeded
    for j in np.flatnonzero(late):
        seen = np.flatnonzero(valid["box"][:, 20 + j])
        moved = tracks["box"][seen[-1], 20 + j] - tracks["box"][seen[0], 20 + j]
        assert np.allclose(moved, [0.2 * 2.0 * (seen[-1] - seen[0]) / F, 0.0, 0.0], atol=1e-3)


def test_depth_at_is_robust_to_invalid_and_edge_pixels():
    depth = np.ones((10, 10))
    depth[2, 2] = 0.0  # one invalid pixel in a flat neighbourhood: the median of the rest
    depth[:, 7:] = 1.5  # a silhouette edge between columns 6 and 7
    depth[8, 1] = np.nan
    depth[8, 2] = 0.0
    depth[9, 1] = 0.0
    depth[7, 1] = 2.0  # row 8, column 1: 3 invalid readings and a stray one leave 5 of 9
    got = depth_at(depth, np.array([[2.0, 2.0], [6.0, 5.0], [7.0, 5.0], [1.0, 8.0], [2.0, 8.0]]), edge_m=0.015)
    assert got[0] == pytest.approx(1.0)
    assert got[1] == pytest.approx(1.0)  # next to the edge: the surface of the pixel's side
    assert got[2] == pytest.approx(1.5)
    assert got[3] == pytest.approx(1.0)
    depth[7, 2] = 0.0  # now only 4 of 9 agree: no reading
    assert np.isnan(depth_at(depth, np.array([[1.0, 8.0]]), edge_m=0.015)[0])


@pytest.mark.parametrize("case", ["size", "empty_mask", "before_start", "not_uint8"])
def test_bad_frames_get_a_typed_error(case):
    rgb, depth = _frames(n=1)[0]
    tracker = PixelTracker(CAMERA)
    with pytest.raises(ParticleDataError) as err:
        if case == "size":
            tracker.start(rgb[:-1], depth[:-1], {"box": _mask()[:-1]}, {"box": 10})
        elif case == "empty_mask":
            tracker.start(rgb, depth, {"box": np.zeros((H, W), bool)}, {"box": 10})
        elif case == "before_start":
            tracker.step(rgb, depth)
        else:
            tracker.start(rgb.astype(np.float32), depth, {"box": _mask()}, {"box": 10})
    assert "\n" not in str(err.value)


def test_bad_tracker_config_is_refused():
    with pytest.raises(ParticleDataError, match="window_px"):
        PixelTrackerConfig(window_px=14)
    with pytest.raises(ParticleDataError, match="rigid_threshold_m"):
        PixelTrackerConfig(rigid_threshold_m=0.0)


def test_ransac_rigid_recovers_the_motion_despite_outliers():
    rng = np.random.default_rng(3)
    src = rng.normal(size=(60, 3)) * 0.05
    angle = 0.4
    R = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    t = np.array([0.1, -0.2, 0.05])
    dst = src @ R.T + t
    dst[:12] += rng.normal(size=(12, 3)) * 0.2  # 20 % gross outliers
    R_hat, t_hat, inliers = ransac_rigid(src, dst, threshold_m=0.005, rng=np.random.default_rng(0))
    assert np.allclose(R_hat, R, atol=1e-9) and np.allclose(t_hat, t, atol=1e-9)
    assert not inliers[:12].any() and inliers[12:].all()
    with pytest.raises(GeometryError):
        ransac_rigid(np.zeros((5, 3)), np.zeros((5, 3)), threshold_m=0.01)
