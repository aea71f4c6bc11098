"""The table-plane segmenter on the real gym_pour first frame, against the segmentation buffer."""

import numpy as np
import pytest

from lerobot_particle.data.errors import ParticleDataError


@pytest.fixture(scope="module")
def first_frame():
    import gymnasium as gym

    import gym_pour
    from lerobot_particle.sim.collect import camera_model

    env = gym.make("gym_pour/PourHuman-v0", image_size=(240, 320), obs_every=0)
    env.reset(seed=4, options={"configuration": "B1->A2"})
    rgb, depth, labels = env.unwrapped.render_views()
    camera = camera_model(env)
    env.close()
    return rgb, depth, labels, camera, {name: gym_pour.scene.LABELS[name] for name in ("bottle", "cup")}


def test_the_masks_match_the_segmentation_buffer_without_reading_it(first_frame):
    from gym_pour.perception import noisy_depth
    from lerobot_particle.data.plane_segmenter import TablePlaneSegmenter

    rgb, depth, labels, camera, label_of = first_frame
    masks = TablePlaneSegmenter(camera).segment(rgb, noisy_depth(depth, np.random.default_rng(0), 0.002, 0.002))
    for name, label in label_of.items():
        truth = labels == label
        iou = (masks[name] & truth).sum() / (masks[name] | truth).sum()
        assert iou > 0.8, (name, iou)


def test_too_few_objects_or_no_depth_is_a_typed_error(first_frame):
    from lerobot_particle.data.plane_segmenter import TablePlaneSegmenter

    rgb, depth, labels, camera, _ = first_frame
    with pytest.raises(ParticleDataError, match="expected 6"):
        TablePlaneSegmenter(camera, objects=("bottle", "cup", "jug", "mug", "pan", "lid")).segment(rgb, depth)
    with pytest.raises(ParticleDataError, match="depth"):
        TablePlaneSegmenter(camera).segment(rgb, None)
