"""Camera model: projection / lifting round trip, and a picture check against MuJoCo."""

import numpy as np
import pytest

from gym_pour import scene
from gym_pour.env import PourEnv
from gym_pour.perception import Camera, lift, noisy_depth, project


def test_project_lift_round_trip():
    cam = Camera()
    rng = np.random.default_rng(0)
    pts = rng.uniform([0.2, -0.3, 0.0], [0.7, 0.3, 0.3], size=(200, 3))
    uv, z = project(pts, cam.K, cam.T_world_cam)
    assert (z > 0).all()
    np.testing.assert_allclose(lift(uv, z, cam.K, cam.T_world_cam), pts, atol=1e-9)
    # the look-at point sits on the principal point
    uv0, _ = project(np.array([cam.look_at_m]), cam.K, cam.T_world_cam)
    np.testing.assert_allclose(uv0[0], cam.K[:2, 2], atol=1e-9)
    R = cam.T_world_cam[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) > 0


def test_depth_noise_scales_with_depth():
    rng = np.random.default_rng(0)
    d = np.full((200, 200), 2.0)
    n = noisy_depth(d, rng, 0.002)
    assert abs((n - d).std() - 0.002 * 4) < 5e-4
    assert (noisy_depth(d, rng, 0.0, dropout=0.5) == 0).mean() == pytest.approx(0.5, abs=0.02)


@pytest.fixture(scope="module")
def human_env():
    env = PourEnv(robot=None, n_grains=10, image_size=(120, 160), depth_noise_std=0.0)
    env.reset(seed=3, options={"configuration": "A1->C2"})
    yield env
    env.close()


def test_picture_not_blank_and_objects_where_segmentation_says(human_env):
    env = human_env
    rgb, depth, labels = env.render_views()
    assert rgb.shape == (120, 160, 3) and rgb.dtype == np.uint8
    assert rgb.std() > 10  # not blank
    K, T = env.camera.K, env.camera.T_world_cam
    for name, T_obj, h in (("cup", env.T_world_cup, env.cup_spec.height_m * 0.5),
                           ("bottle", env.info_T_world_bottle(), env.bottle_spec.grasp_height_m)):
        mask = labels == scene.LABELS[name]
        assert mask.sum() > 50, name
        # the object's axis point projects into its own mask
        uv, z = project(T_obj[:3, 3][None] + [0, 0, h], K, T)
        u, v = np.round(uv[0]).astype(int)
        assert mask[v - 1:v + 2, u - 1:u + 2].any(), name
        # the rendered depth at that pixel is the object's front surface: a bit nearer than the axis
        assert z[0] - 0.08 < depth[v, u] < z[0], name
        # and the RGB there has the object's colour
        col = np.array(env.cup_spec.rgba[:3] if name == "cup" else env.bottle_spec.rgba[:3]) * 255
        assert np.abs(rgb[mask].mean(axis=0) - col).max() < 90, name


def test_lifted_particles_lie_on_objects(human_env):
    obs = human_env._observe(np.random.default_rng(0))
    cup = obs["particles.cup"]
    c = human_env.T_world_cup[:3, 3]
    r = np.hypot(cup[:, 0] - c[0], cup[:, 1] - c[1])
    assert cup.shape == (64, 3) and cup.dtype == np.float32
    assert (r < human_env.cup_spec.outer_radius_m + 0.004).all()
    assert (cup[:, 2] > -0.003).all() and (cup[:, 2] < human_env.cup_spec.height_m + 0.004).all()
    b = obs["particles.bottle"]
    cb = human_env.info_T_world_bottle()[:3, 3]
    rb = np.hypot(b[:, 0] - cb[0], b[:, 1] - cb[1])
    assert (rb < human_env.bottle_spec.body_outer_radius_m + 0.004).all()
