"""A trial ends once the policy's plan is executed and the grains stay settled (grid.run_trial),
on a real MuJoCo episode: the same episode as the full-length one up to there, whose outcome it keeps."""

import gymnasium as gym
import pytest
import torch

import gym_pour  # noqa: F401  (registers the envs)
from lerobot_particle.evaluation.trial import SETTLED_STEPS_TO_END, run_trial

STEPS = 60


class HoldStill:
    """Holds the grasped bottle where it starts (identity relative poses); says its "plan" is
    executed after ``plan_steps`` calls, as the particle policy does after its last frame."""

    def __init__(self, plan_steps: int | None):
        self.plan_steps = plan_steps
        self.reset()

    def reset(self):
        self.calls = 0

    def select_action(self, batch):
        self.calls += 1
        return torch.tensor([[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]])

    @property
    def plan_executed(self) -> bool:
        return self.plan_steps is not None and self.calls >= self.plan_steps


def _trial(policy, stop_when_settled: bool) -> dict:
    env = gym.make("gym_pour/PourFranka-v0", configuration="A2->B2", n_grains=6, max_episode_steps=STEPS,
                   start_lift_m=0.09, action_frame="relative", obs_every=0)
    try:
        return run_trial(env, policy, lambda b: b, lambda a: a, seed=3, stop_when_settled=stop_when_settled)
    finally:
        env.close()


@pytest.fixture(scope="module")
def full():
    return _trial(HoldStill(plan_steps=5), stop_when_settled=False)


def test_a_trial_ends_once_the_plan_is_executed_and_the_grains_settled(full):
    early = _trial(HoldStill(plan_steps=5), stop_when_settled=True)
    assert full["steps"] == STEPS and full["settled_end_step"] is not None
    assert 5 + SETTLED_STEPS_TO_END - 1 <= early["steps"] == early["settled_end_step"] == full["settled_end_step"] < STEPS
    # the full episode's outcome at that step is its final one (the bottle is held still)
    assert full["when_settled"]["outcome"] == full["outcome"] == early["outcome"]
    assert full["when_settled"]["grains"] == early["grains"] and "when_settled" not in early


def test_a_policy_that_does_not_say_its_plan_is_executed_runs_the_whole_episode():
    record = _trial(HoldStill(plan_steps=None), stop_when_settled=True)
    assert record["steps"] == STEPS and record["settled_end_step"] is None
