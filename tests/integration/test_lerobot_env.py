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
