"""The policy's feasibility filter on a real PourFranka-v0 observation (observation.state)."""

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from policy_helpers import make_tiny_policy

import gym_pour  # noqa: F401
from lerobot_particle.planning import get_arm, tool_offset_from_observation, track_ik
from lerobot_particle.policy.errors import ParticlePolicyError


@pytest.fixture(scope="module")
def observed():
    env = gym.make("gym_pour/PourFranka-v0", configuration="A1->C1", n_grains=5, start_lift_m=0.09,
                   action_frame="relative", obs_every=0)
    obs, info = env.reset(seed=0)
    env.close()
    return {k: torch.as_tensor(obs[k])[None] for k in ("particles.bottle", "particles.cup", "agent_pos")}


def _plain_ik_of_actions(res, observed, min_margin_rad):
    """Plain IK (no clearances) of the executed actions, from the observed arm state."""
    from scipy.spatial.transform import Rotation

    state = observed["agent_pos"][0].double().numpy()
    arm = get_arm("franka")
    T_tool0 = np.eye(4)
    T_tool0[:3, :3] = Rotation.from_quat(state[3:7], scalar_first=True).as_matrix()
    T_tool0[:3, 3] = state[:3]
    a = res.actions.astype(np.float64)
    D = np.repeat(np.eye(4)[None], len(a), axis=0)
    D[:, :3, :3] = Rotation.from_quat(a[:, 3:7], scalar_first=True).as_matrix()
    D[:, :3, 3] = a[:, :3]
    return track_ik(arm, (D @ T_tool0)[None], state[7:], tool_offset_from_observation(arm, state[7:], T_tool0),
                    min_margin_rad=min_margin_rad)


def _plan(tiny_meta, observed, **overrides):
    policy = make_tiny_policy(tiny_meta, feasibility_arm="franka", **overrides).eval()
    res = policy.plan(observed["particles.bottle"], observed["particles.cup"], ["pour"], num_candidates=4,
                      generator=torch.Generator().manual_seed(0), robot_state=observed["agent_pos"])[0]
    f = res.feasibility
    assert f.arm == "franka" and 1 <= f.tried <= 4 and f.spin_deg in policy.config.feasibility_spins_deg
    if not f.feasible:
        assert f.tried == min(4, policy.config.feasibility_max_candidates)  # all were tried before giving up
    return policy, res, f


def test_the_executed_plan_is_the_one_the_arm_check_reported(tiny_meta, observed):
    """Plain IK (the clearances off): re-checking the executed actions gives the same verdict and
    the same first failure."""
    policy, res, f = _plan(tiny_meta, observed, feasibility_target_clearance_m=None, feasibility_floor_clearance_m=None)
    ik = _plain_ik_of_actions(res, observed, math.radians(policy.config.feasibility_min_margin_deg))
    assert bool(ik.feasible[0]) == f.feasible
    if not f.feasible:
        assert abs(int(ik.first_failure[0]) - f.first_failure) <= 1  # float32 actions


def test_the_default_clearances_only_add_failures(tiny_meta, observed):
    """With the clearances (the default), a plan the planner calls feasible is feasible for plain
    IK too, and one it rejects fails no later than plain IK says."""
    policy, res, f = _plan(tiny_meta, observed)
    assert policy.config.feasibility_target_clearance_m == 0.05 and policy.config.feasibility_floor_clearance_m == 0.08
    ik = _plain_ik_of_actions(res, observed, math.radians(policy.config.feasibility_min_margin_deg))
    if f.feasible:
        assert bool(ik.feasible[0])
    elif not ik.feasible[0]:
        assert f.first_failure <= int(ik.first_failure[0]) + 1  # float32 actions


def test_the_filter_needs_the_robot_state(tiny_meta, observed):
    policy = make_tiny_policy(tiny_meta, feasibility_arm="kinova").eval()
    with pytest.raises(ParticlePolicyError, match="observation.state"):
        policy.plan(observed["particles.bottle"], observed["particles.cup"], ["pour"], num_candidates=2)
    with pytest.raises(ParticlePolicyError, match=r"\(1, 14\)"):
        policy.plan(observed["particles.bottle"], observed["particles.cup"], ["pour"], num_candidates=2,
                    robot_state=observed["agent_pos"][:, :7])


def test_unknown_arm_is_refused():
    from lerobot_particle.policy import ParticleDiffusionConfig

    with pytest.raises(ParticlePolicyError, match="feasibility_arm"):
        ParticleDiffusionConfig(feasibility_arm="ur5")


def test_a_lifted_path_is_the_same_path_raised_and_reported(tiny_meta, observed):
    """With lifts, the plan reports the height it executes, and every lift only raises the path."""
    _, base, f0 = _plan(tiny_meta, observed, feasibility_lifts_m=None)
    _, res, f = _plan(tiny_meta, observed, feasibility_lifts_m=(0.0, 0.04, 0.08))
    assert f0.lift_m == 0.0 and f.lift_m in (0.0, 0.04, 0.08)
    if f0.feasible:  # the unlifted rows come first: a feasible plan needs no lift
        assert f.lift_m == 0.0 and f.spin_deg == f0.spin_deg
        np.testing.assert_array_equal(res.actions, base.actions)


@pytest.mark.parametrize("lifts", [(0.0, -0.04), (0.0, 0.5), (True,)])
def test_lifts_outside_a_table_top_detour_are_refused(tiny_meta, lifts):
    with pytest.raises(ParticlePolicyError, match="feasibility_lifts_m"):
        make_tiny_policy(tiny_meta, feasibility_arm="franka", feasibility_lifts_m=lifts)
