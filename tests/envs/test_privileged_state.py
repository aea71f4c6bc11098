"""``privileged_state=True``: the objects' true poses as the "environment_state" observation, in
real small MuJoCo episodes (the privileged baseline's input); off by default."""

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env

from gym_pour.spaces import ENVIRONMENT_STATE_NAMES
from gym_pour.transforms import T_to_pose, make_T, quat_to_mat, rot_axis, tilt_angle


def _true_poses(info) -> np.ndarray:
    """The 14-vector of info's true poses: bottle (x, y, z, qw, qx, qy, qz), then the cup."""
    return np.concatenate([T_to_pose(info["T_world_bottle"]), T_to_pose(info["T_world_cup"])])


def _tilted(pose, deg: float) -> np.ndarray:
    """A bottle target ``deg`` degrees further tilted about the world x axis, same position."""
    R = rot_axis([1.0, 0.0, 0.0], np.radians(deg)) @ quat_to_mat(pose[3:])
    return T_to_pose(make_T(R, pose[:3])).astype(np.float32)


def test_check_env_passes_and_the_space_has_the_poses():
    env = gym.make("gym_pour/PourFranka-v0", n_grains=8, privileged_state=True)
    check_env(env.unwrapped, skip_render_check=True)
    space = env.observation_space["environment_state"]
    assert space.shape == (14,) and space.dtype == np.float32 and len(ENVIRONMENT_STATE_NAMES) == 14
    assert ENVIRONMENT_STATE_NAMES[:4] == ["bottle_x", "bottle_y", "bottle_z", "bottle_qw"]
    assert ENVIRONMENT_STATE_NAMES[7:] == ["cup_x", "cup_y", "cup_z", "cup_qw", "cup_qx", "cup_qy", "cup_qz"]
    obs, _ = env.reset(seed=0)
    assert obs in env.observation_space
    env.close()


def test_the_observation_is_the_true_poses_every_step_while_the_bottle_tilts_and_the_cup_slides():
    env = gym.make("gym_pour/PourFranka-v0", n_grains=6, configuration="A2->C2", privileged_state=True, start_lift_m=0.09,
                   cup_shift={"offset_m": [0.04, 0.0], "at": 2, "duration_s": 0.3})
    obs, info = env.reset(seed=3)
    state0 = obs["environment_state"]
    assert state0.dtype == np.float32 and state0.shape == (14,)
    np.testing.assert_allclose(state0, _true_poses(info), atol=1e-6)
    np.testing.assert_allclose(state0[:2], info["T_world_bottle"][:2, 3], atol=1e-6)
    assert 0.08 < state0[2] < 0.11  # grasped start_lift_m (9 cm) above the table
    pose = env.unwrapped.bottle_pose()
    for _ in range(8):
        pose = _tilted(pose, 4.0)
        obs, _, terminated, _, info = env.step(pose)
        assert not terminated and obs in env.observation_space
        np.testing.assert_allclose(obs["environment_state"], _true_poses(info), atol=1e-6)
    tilt = np.degrees(tilt_angle(info["T_world_bottle"][:3, :3]))
    assert tilt > 10  # the bottle really turned, and the observation followed it
    assert np.abs(obs["environment_state"][3:7] - state0[3:7]).max() > 0.05
    assert obs["environment_state"][7] - state0[7] > 0.03  # the cup slid 4 cm in +x
    env.close()


def test_off_by_default_and_stale_with_obs_every():
    env = gym.make("gym_pour/PourFranka-v0", n_grains=4)
    obs, _ = env.reset(seed=0)
    assert "environment_state" not in obs and "environment_state" not in env.observation_space.spaces
    env.close()
    env = gym.make("gym_pour/PourFranka-v0", n_grains=4, obs_every=0, privileged_state=True)
    obs, info0 = env.reset(seed=0)
    for _ in range(3):
        obs, _, _, _, info = env.step(_tilted(env.unwrapped.bottle_pose(), 5.0))
    # obs_every=0: like the rest of the observation, the poses are the reset's (info["obs_age"] says so)
    assert info["obs_age"] == 3
    np.testing.assert_allclose(obs["environment_state"], _true_poses(info0), atol=1e-6)
    env.close()

