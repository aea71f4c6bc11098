import numpy as np
import pytest

from lerobot_particle import geometry as g
from lerobot_particle.data.camera import CameraModel, project_points
from lerobot_particle.sim.tracker import SimulatedTracker, TrackerNoise

LABEL = {"bottle": 2}


def make_camera():
    T = np.eye(4)
    T[:3, :3] = np.array([[0.0, -1, 0], [0, 0, -1], [1, 0, 0]]).T  # at the origin looking along +x
    return CameraModel(K=[[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]], dist=[], T_world_cam=T, width=320, height=240)


def pose(x=1.0, z=0.0, angle=0.0):
    T = np.eye(4)
    T[:3, :3] = g.axis_angle_matrix([0, 1.0, 0], angle)
    T[:3, 3] = [x, 0.0, z]
    return T


@pytest.fixture
def setup(rng):
    cam = make_camera()
    pts = g.cylinder_surface_points(200, rng, radius_m=0.035, height_m=0.2, base=(1.0, 0.0, -0.1))
    depth = np.full((240, 320), 1.0)  # what renders at each pixel: the object, ~1 m away
    labels = np.full((240, 320), 2)
    return cam, pts, depth, labels


def run(tracker, poses, depth, labels):
    frames = [tracker.observe({"bottle": T}, depth, labels, LABEL) for T in poses]
    return np.stack([f["bottle"][0] for f in frames]), np.stack([f["bottle"][1] for f in frames])


def test_noise_free_tracker_follows_the_rigid_motion(setup, rng):
    cam, pts, depth, labels = setup
    quiet = TrackerNoise(0.0, 0.0, 0.0, 0.0, 0.0)
    trk = SimulatedTracker(cam, quiet, rng)
    poses = [pose(angle=a) for a in np.linspace(0, 1.0, 10)]
    trk.start({"bottle": pts}, {"bottle": poses[0]})
    track, valid = run(trk, poses, depth, labels)
    assert valid.all()
    np.testing.assert_allclose(track, g.apply_poses(pts, np.stack(poses)), atol=1e-9)


def test_noise_magnitudes_match_the_model(setup, rng):
    cam, pts, depth, labels = setup
    noise = TrackerNoise(depth_std_at_1m_m=0.004, lateral_std_m=0.0, drift_std_m=0.0, invalid_depth_prob=0.0, lost_track_fraction=0.0)
    trk = SimulatedTracker(cam, noise, rng)
    trk.start({"bottle": pts}, {"bottle": pose()})
    track, valid = run(trk, [pose()] * 20, depth, labels)
    err = track - pts[None]
    depth_err = err[..., 0]  # the camera looks along +x: depth error is along x
    z = project_points(pts, cam)[:, 2]
    assert np.std(depth_err / z**2) == pytest.approx(0.004, rel=0.1)
    assert np.abs(err[..., 1:]).max() < 2e-3  # lateral error only from the ray's slant


def test_occluded_particles_are_invalid(setup, rng):
    cam, pts, depth, labels = setup
    trk = SimulatedTracker(cam, TrackerNoise(lost_track_fraction=0.0, invalid_depth_prob=0.0), rng)
    trk.start({"bottle": pts}, {"bottle": pose()})
    hand_depth, hand_labels = depth.copy(), labels.copy()
    hand_depth[:, :160], hand_labels[:, :160] = 0.5, 6  # a hand in front of the left half
    _, valid = run(trk, [pose()], hand_depth, hand_labels)
    u = project_points(pts, cam)[:, 0]
    assert not valid[0, u < 159].any() and valid[0, u > 161].all()


def test_lost_tracks_are_outliers_that_cleaning_removes(setup, rng):
    cam, pts, depth, labels = setup
    noise = TrackerNoise(lost_track_fraction=0.1)
    trk = SimulatedTracker(cam, noise, rng)
    poses = [pose(x=1.0 - 0.4 * s, z=0.3 * s) for s in np.linspace(0, 1, 60)]
    trk.start({"bottle": pts}, {"bottle": poses[0]}, num_frames_hint=30)
    track, valid = run(trk, poses, depth, labels)
    lost = trk._lost_at["bottle"] >= 0
    assert 5 <= lost.sum() <= 40
    truth = g.apply_poses(pts, np.stack(poses))
    far = np.linalg.norm(np.nan_to_num(track[-1] - truth[-1]), axis=1) > 0.1
    assert far[lost].mean() > 0.8  # lost tracks end far from the object
    cleaned = g.clean_tracks(track, valid)
    assert not set(np.flatnonzero(lost)) & set(cleaned.kept.tolist())
    kept_err = np.linalg.norm(cleaned.tracks - truth[:, cleaned.kept], axis=-1)
    assert kept_err.mean() < 0.01
