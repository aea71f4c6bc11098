import numpy as np
import pytest
from demo_factory import look_at

from lerobot_particle.data.camera import CameraModel


@pytest.fixture(scope="session")
def camera() -> CameraModel:
    """A read-only camera model (session-wide: module fixtures build datasets with it)."""
    K = np.array([[600.0, 0, 320.0], [0, 600.0, 240.0], [0, 0, 1]])
    dist = np.array([0.09, -0.25, 0.001, -0.0005, 0.1])  # Azure-Kinect-like magnitudes
    return CameraModel(K=K, dist=dist, T_world_cam=look_at([0.0, -0.9, 0.6], [0.0, 0.1, 0.1]), width=640, height=480)
