"""Appearance variants (visual only) and extra RGB cameras of gym_pour, on real MuJoCo renders."""

import gymnasium as gym
import numpy as np
import pytest

import gym_pour  # noqa: F401
from gym_pour import PourEnvError, scene
from gym_pour.perception import Camera


@pytest.fixture(scope="module")
def renders():
    """Front image (60 x 80) after the same seeded reset, per appearance, plus the env."""
    env = gym.make("gym_pour/PourHuman-v0", image_size=(60, 80), n_grains=10, render_size=(60, 80))
    out = {}
    for name in scene.APPEARANCES:
        obs, info = env.reset(seed=3, options={"appearance": name, "configuration": "A1->C1"})
        out[name] = (obs["pixels"], info["T_world_bottle"], env.unwrapped.grain_positions())
    env.close()
    return out


def test_default_scene_has_no_appearance_extras():
    xml = scene.scene_xml(scene.cup_spec("original"), "", 1, Camera().mjcf())
    assert xml == scene.scene_xml(scene.cup_spec("original"), "", 1, Camera().mjcf(), appearance="default")
    assert "backdrop" not in xml and "table_tex" not in xml and 'rgba="0.62 0.48 0.34 1"' in xml


def test_every_variant_renders_and_differs_from_default(renders):
    assert set(renders) == {"default", "table_dark", "table_texture", "background", "lighting"}
    ref = renders["default"][0].astype(float)
    for name, (img, _, _) in renders.items():
        assert img.shape == (60, 80, 3) and img.dtype == np.uint8
        diff = np.abs(img.astype(float) - ref).mean()
        if name == "default":
            assert diff == 0.0
        else:
            assert diff > 2.0, f"{name}: mean pixel difference {diff:.2f} from default"


def test_variants_change_what_they_say(renders):
    ref = renders["default"][0].astype(float)
    table = np.s_[45:, 20:60]  # lower middle of the front view: table top
    assert renders["table_dark"][0][table].mean() < 0.6 * ref[table].mean()

    def lum(img):
        return img[table].astype(float).mean(-1)

    assert lum(renders["table_texture"][0]).std() > 2 * lum(ref).std()  # checker pattern
    assert renders["lighting"][0].astype(float).mean() < ref.mean()  # dimmer headlight
    top = np.s_[:6]  # behind the robot: the backdrop
    assert np.abs(renders["background"][0][top].astype(float) - ref[top]).mean() > 10


def test_appearance_is_visual_only(renders):
    _, T_ref, g_ref = renders["default"]
    for name, (_, T, g) in renders.items():
        np.testing.assert_allclose(T, T_ref, atol=1e-9, err_msg=name)
        np.testing.assert_allclose(g, g_ref, atol=1e-9, err_msg=name)


def test_unknown_appearance_raises():
    with pytest.raises(PourEnvError, match="unknown appearance 'neon'.*table_dark"):
        gym.make("gym_pour/PourHuman-v0", appearance="neon")
    env = gym.make("gym_pour/PourHuman-v0", n_grains=5, image_size=(30, 40))
    with pytest.raises(PourEnvError, match="unknown appearance"):
        env.reset(seed=0, options={"appearance": "neon"})
    with pytest.raises(PourEnvError, match="unknown appearance"):
        scene.scene_xml(scene.cup_spec("original"), "", 1, Camera().mjcf(), appearance="neon")


def test_side_camera_render_rgb():
    env = gym.make("gym_pour/PourFranka-v0", image_size=(32, 32), n_grains=5, extra_cameras=("side",),
                   start_lift_m=0.09)
    base = env.unwrapped
    with pytest.raises(PourEnvError, match="reset"):
        base.render_rgb("side")
    obs, _ = env.reset(seed=0, options={"configuration": "A1->B1"})
    side = base.render_rgb("side", (32, 32))
    assert side.shape == (32, 32, 3) and side.dtype == np.uint8 and side.std() > 5
    assert base.render_rgb("side").shape == (96, 96, 3)  # the camera's own size
    np.testing.assert_array_equal(base.render_rgb("front", (32, 32)), obs["pixels"])
    assert np.abs(side.astype(float) - obs["pixels"]).mean() > 10
    with pytest.raises(PourEnvError, match="unknown camera 'wrist'"):
        base.render_rgb("wrist")
    with pytest.raises(PourEnvError, match="offscreen"):
        base.render_rgb("side", (2000, 2000))
    with pytest.raises(PourEnvError, match="unknown extra camera"):
        gym.make("gym_pour/PourFranka-v0", extra_cameras=("top_secret",))
    env.close()
