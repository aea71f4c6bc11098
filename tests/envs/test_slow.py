"""Slow checks: the oracle pours on a few configurations per arm; full human demos spill little."""

import gymnasium as gym
import numpy as np
import pytest

import gym_pour  # noqa: F401
from gym_pour.oracle import run_oracle

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("arm, configs", [
    ("franka", ["A1->C1", "C2->B1", "B2->A1"]),
    ("kinova", ["A2->B2", "C2->B2", "B2->C2"]),
])
def test_oracle_pours(arm, configs):
    env = gym.make(f"gym_pour/Pour{arm.capitalize()}-v0", n_grains=60, obs_every=0)
    for cfg in configs:
        info = run_oracle(env, seed=0, options={"configuration": cfg})
        assert info["sim_fault"] == "", (cfg, info["sim_fault"])
        assert info["infeasible"] == "", (cfg, info["infeasible"])
        assert info["is_success"], (cfg, info["grains"], info["outcome"])
    env.close()


def test_full_human_demos_spill_little():
    env = gym.make("gym_pour/PourHuman-v0", n_grains=60, obs_every=0)
    spilled, in_cup = [], []
    for seed, cfg in enumerate(["A1->C1", "C2->B1", "B1->A2"]):
        obs, info = env.reset(seed=seed, options={"configuration": cfg})
        while True:
            obs, r, term, trunc, info = env.step(env.action_space.sample())
            if term or trunc:
                break
        assert term and info["sim_fault"] == ""
        spilled.append(info["grains"]["spilled"])
        in_cup.append(info["grains"]["in_cup"])
    assert np.mean(spilled) <= 3, spilled
    assert min(in_cup) >= 50, in_cup
    env.close()
