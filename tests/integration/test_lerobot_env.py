"""``--env.type=pour`` through LeRobot's own env factory (real MuJoCo, vectorised as lerobot-eval does)."""

import numpy as np

import lerobot_policy_particle  # noqa: F401  (registers the plugin, as LeRobot's discovery does)


def test_pour_env_config_makes_vector_envs_that_lerobot_can_step():
    from lerobot.envs.configs import EnvConfig
    from lerobot.envs.factory import make_env
    from lerobot.envs.utils import preprocess_observation

    cls = EnvConfig.get_choice_class("pour")
    cfg = cls(task="PourFranka-v0", configuration="A2->C2", n_grains=8, obs_every=0, episode_length=5)
    assert cfg.gym_id == "gym_pour/PourFranka-v0" and cfg.package_name == "gym_pour"
    envs = make_env(cfg, n_envs=1)
    vec = envs["pour"][0]
    obs, info = vec.reset(seed=0)
    batch = preprocess_observation(obs)
    assert batch["observation.particles.bottle"].shape == (1, 64, 3)
    assert batch["observation.particles.cup"].shape == (1, 64, 3)
    assert batch["observation.image"].shape == (1, 3, 120, 160)
    assert batch["observation.state"].shape == (1, 14)
    assert set(cfg.features_map.values()) >= {"observation.particles.bottle", "observation.image", "action"}
    assert list(vec.call("task_description"))[0].startswith("Pour")
    identity = np.array([[0, 0, 0, 1, 0, 0, 0]], dtype=np.float32)
    for _ in range(5):
        obs, reward, terminated, truncated, info = vec.step(identity)
    assert truncated[0] or terminated[0]  # the TimeLimit of episode_length
    vec.close()


def test_the_default_task_is_the_full_one_with_tcp_and_gripper_actions():
    from lerobot.envs.configs import EnvConfig
    from lerobot.envs.factory import make_env
    from lerobot.envs.utils import preprocess_observation

    cfg = EnvConfig.get_choice_class("pour")(n_grains=8, obs_every=0, episode_length=3)
    assert cfg.gym_id == "gym_pour/PourFrankaFull-v0" and cfg.features["action"].shape == (8,)
    assert cfg.gym_kwargs["action_frame"] == "world" and "start_lift_m" not in cfg.gym_kwargs
    vec = make_env(cfg, n_envs=1)["pour"][0]
    obs, info = vec.reset(seed=0)
    batch = preprocess_observation(obs)
    assert batch["observation.state"].shape == (1, 15)  # tool pose, 7 joints, the gripper's opening
    hold = np.array([vec.call("hold_action")[0]], dtype=np.float32)
    for _ in range(3):
        obs, reward, terminated, truncated, info = vec.step(hold)
    assert truncated[0] or terminated[0]
    vec.close()


def test_privileged_state_reaches_lerobot_as_observation_environment_state():
    from lerobot.configs.types import FeatureType
    from lerobot.envs.configs import EnvConfig
    from lerobot.envs.factory import make_env
    from lerobot.envs.utils import preprocess_observation
    from lerobot.utils.constants import OBS_ENV_STATE

    cls = EnvConfig.get_choice_class("pour")
    assert "environment_state" not in cls().features and cls().gym_kwargs["privileged_state"] is False
    cfg = cls(task="PourFranka-v0", configuration="A1->C1", n_grains=8, action_frame="absolute", privileged_state=True,
              episode_length=3)
    feature = cfg.features["environment_state"]
    assert feature.type == FeatureType.ENV and feature.shape == (14,)
    assert cfg.features_map["environment_state"] == OBS_ENV_STATE and cfg.gym_kwargs["privileged_state"] is True
    vec = make_env(cfg, n_envs=1)["pour"][0]
    obs, info = vec.reset(seed=0)
    batch = preprocess_observation(obs)
    state = batch[OBS_ENV_STATE]
    assert state.shape == (1, 14) and batch["observation.state"].shape == (1, 14)
    bottle = info["T_world_bottle"][0]
    np.testing.assert_allclose(state[0, :3].numpy(), bottle[:3, 3], atol=1e-6)  # the bottle's true position
    vec.close()


def test_perturbations_from_json_or_the_form_draccus_leaves():
    import pytest

    from lerobot_particle.errors import ParticleError
    from lerobot_particle.lerobot_env import PourEnvConfig, perturbation_kwargs

    want = {"cup_shift": {"offset_m": [0.05, 0.0], "at": "tilt_onset"}}
    assert perturbation_kwargs('{"offset_m": [0.05, 0.0], "at": "tilt_onset"}', None, None) == want
    assert perturbation_kwargs(str(want["cup_shift"]), None, None) == want  # draccus: a mapping, then its repr
    assert PourEnvConfig(first_frame_noise=5.0).gym_kwargs["first_frame_noise"] == 5.0
    assert "cup_shift" not in PourEnvConfig().gym_kwargs
    assert "position_jitter_m" not in PourEnvConfig().gym_kwargs  # gym_pour's default placement
    assert PourEnvConfig(position_jitter_m=0.1).gym_kwargs["position_jitter_m"] == 0.1
    with pytest.raises(ParticleError, match="cup_shift='{offset' is not JSON"):
        perturbation_kwargs("{offset", None, None)
