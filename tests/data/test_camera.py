import numpy as np
import pytest

from lerobot_particle.data import ParticleDataError
from lerobot_particle.data.camera import CameraModel, lift_uvd, project_points, undistort_pixels


def test_lift_inverts_projection_with_distortion(camera, rng):
    pts = rng.uniform([-0.3, -0.1, 0.0], [0.3, 0.4, 0.3], size=(500, 3))
    uvd = project_points(pts, camera)
    assert np.all((uvd[:, 0] > 0) & (uvd[:, 0] < 640) & (uvd[:, 1] > 0) & (uvd[:, 1] < 480))
    np.testing.assert_allclose(lift_uvd(uvd, camera), pts, atol=2e-5)  # 10 iterations: ~10 µm


def test_ignoring_distortion_would_be_wrong(camera, rng):
    pts = rng.uniform([-0.3, -0.1, 0.0], [0.3, 0.4, 0.3], size=(200, 3))
    uvd = project_points(pts, camera)
    pinhole = CameraModel(K=camera.K, dist=np.zeros(5), T_world_cam=camera.T_world_cam, width=640, height=480)
    assert np.abs(lift_uvd(uvd, pinhole) - pts).max() > 1e-3  # millimetres of error off-centre


def test_undistort_of_the_principal_point_is_zero(camera):
    np.testing.assert_allclose(undistort_pixels(np.array([[320.0, 240.0]]), camera), 0.0, atol=1e-12)


def test_invalid_depth_lifts_to_nan(camera):
    uvd = np.array([[300.0, 200.0, 0.0], [300.0, 200.0, np.nan], [300.0, 200.0, 1.0], [np.inf, 1.0, 1.0]])
    out = lift_uvd(uvd, camera)
    assert np.isnan(out[[0, 1, 3]]).all() and np.isfinite(out[2]).all()


def test_camera_validation():
    with pytest.raises(ParticleDataError, match="focal"):
        CameraModel(K=np.zeros((3, 3)), dist=[], T_world_cam=np.eye(4), width=1, height=1)
    with pytest.raises(ParticleDataError, match="proper rotation"):
        CameraModel(K=np.eye(3), dist=[], T_world_cam=np.diag([1.0, 1.0, -1.0, 1.0]), width=1, height=1)
    with pytest.raises(ParticleDataError, match="coefficients"):
        CameraModel(K=np.eye(3), dist=[0.1, 0.2, 0.3], T_world_cam=np.eye(4), width=1, height=1)


def test_camera_round_trips_through_a_dict(camera):
    back = CameraModel.from_dict(camera.to_dict())
    np.testing.assert_array_equal(back.K, camera.K)
    np.testing.assert_array_equal(back.T_world_cam, camera.T_world_cam)
