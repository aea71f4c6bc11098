import numpy as np
import pytest

from lerobot_particle.data import ParticleDataError
from lerobot_particle.data.camera import project_points
from lerobot_particle.data.trackers import load_spatialtracker_uvd, load_tapip3d_npz


@pytest.fixture
def world_track(rng):
    return rng.uniform([-0.2, 0.0, 0.0], [0.2, 0.3, 0.3], size=(12, 30, 3))


def test_spatialtracker_uvd_is_lifted_with_the_given_camera(tmp_path, camera, world_track):
    uvd = project_points(world_track, camera)
    vis = np.ones(uvd.shape[:2], bool)
    vis[3, 4] = False
    uvd[5, 6, 2] = 0.0  # invalid depth
    path = tmp_path / "st.npz"
    np.savez(path, pred_tracks=uvd[None], pred_visibility=vis[None])
    pts, valid = load_spatialtracker_uvd(path, camera)
    assert not valid[3, 4] and not valid[5, 6] and valid.sum() == valid.size - 2
    assert np.isnan(pts[3, 4]).all()
    np.testing.assert_allclose(pts[valid], world_track[valid], atol=2e-5)


def test_tapip3d_npz_goes_to_the_world_with_the_hand_eye_calibration(tmp_path, camera, world_track, rng):
    # the tracker's world is some arbitrary frame; extrinsics map it to each camera
    T_cam_world = np.linalg.inv(camera.T_world_cam)
    T_tracker_world = np.eye(4)
    T_tracker_world[:3, 3] = [0.1, -0.2, 0.3]
    T_cam_tracker = T_cam_world @ np.linalg.inv(T_tracker_world)
    coords = world_track @ T_tracker_world[:3, :3].T + T_tracker_world[:3, 3]
    T = len(coords)
    visibs = np.ones((T, coords.shape[1], 1), np.float32)
    visibs[2, 7] = 0.0
    path = tmp_path / "tap.npz"
    np.savez(path, coords=coords, visibs=visibs, intrinsics=np.repeat(camera.K[None], T, 0),
             extrinsics=np.repeat(T_cam_tracker[None], T, 0))
    out = load_tapip3d_npz(path, camera.T_world_cam)
    assert not out["valid"][2, 7]
    np.testing.assert_allclose(out["points"][out["valid"]], world_track[out["valid"]], atol=1e-9)


@pytest.mark.parametrize(
    "fields, match",
    [
        ({"coords": np.zeros((4, 5, 2))}, "coords"),
        ({"coords": np.zeros((4, 5, 3))}, "visibs"),
        ({"coords": np.zeros((4, 5, 3)), "visibs": np.ones((4, 6)), "intrinsics": np.zeros((4, 3, 3)),
          "extrinsics": np.zeros((4, 4, 4))}, "visibs"),
        ({"coords": np.zeros((4, 5, 3)), "visibs": np.ones((4, 5)), "intrinsics": np.zeros((4, 3, 3)),
          "extrinsics": np.zeros((3, 4, 4))}, "extrinsics"),
    ],
)
def test_misshaped_npz_names_the_field(tmp_path, fields, match):
    path = tmp_path / "bad.npz"
    np.savez(path, **fields)
    with pytest.raises(ParticleDataError, match=match) as exc:
        load_tapip3d_npz(path)
    assert "bad.npz" in str(exc.value)


def test_truncated_npz_is_a_clear_error(tmp_path, world_track):
    path = tmp_path / "cut.npz"
    np.savez(path, coords=world_track, visibs=np.ones(world_track.shape[:2]))
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(ParticleDataError, match="truncated"):
        load_tapip3d_npz(path)


def test_missing_file(tmp_path, camera):
    with pytest.raises(ParticleDataError, match="not found"):
        load_spatialtracker_uvd(tmp_path / "nope.npz", camera)
