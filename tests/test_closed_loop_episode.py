"""A planted perturbation that open loop provably misses and the closed loop recovers, in a
real MuJoCo episode: the env's scripted oracle pour, turned into ``relative_pose_wxyz``
displacements, is the plan; the cup slides 5 cm when the tilt begins."""

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
gym_pour = pytest.importorskip("gym_pour")

from gym_pour.oracle import plan_oracle  # noqa: E402
from lerobot_particle.geometry.transforms import matrix_to_quaternion_wxyz, pose_from_position_quaternion  # noqa: E402
from lerobot_particle.planning.closed_loop import PlanServo  # noqa: E402

CUP_SHIFT = {"cup_shift": {"offset_m": [0.05, 0.0], "at": "tilt_onset"}}


def _relative(world_actions, T_world_bottle_first):
    """The oracle's world poses as displacements since the first frame (the particle policy's actions)."""
    inv = np.linalg.inv(T_world_bottle_first)
    out = []
    for a in world_actions:
        D = pose_from_position_quaternion(a[:3], a[3:7]) @ inv
        out.append(np.concatenate([D[:3, 3], matrix_to_quaternion_wxyz(D[:3, :3])]))
    return np.asarray(out, dtype=np.float32)


def _pour(closed_loop: bool, every: int = 2) -> dict:
    env = gym.make("gym_pour/PourFranka-v0", configuration="A1->C1", start_lift_m=0.09, action_frame="relative",
                   obs_every=every).unwrapped
    try:
        obs, info = env.reset(seed=3, options=CUP_SHIFT)
        plan = _relative(plan_oracle(env), env.T_world_bottle_first)
        servo = PlanServo(plan, obs["particles.cup"], obs["particles.bottle"], info["T_world_tcp"])
        for i in range(len(plan) + 60):
            if closed_loop and i > 0 and i % every == 0:
                servo.observe(obs["particles.cup"], obs["particles.bottle"], info["T_world_tcp"])
            action = servo.next_action() if closed_loop else plan[min(i + 1, len(plan) - 1)]
            obs, _, terminated, _, info = env.step(action)
            if terminated or info["infeasible"]:
                break
        return {**info, "waited": servo.waited}
    finally:
        env.close()


@pytest.mark.slow
def test_cup_shift_missed_open_loop_recovered_closed_loop():
    open_loop = _pour(closed_loop=False)
    assert open_loop["perturbations"]["cup_shift"] is not None  # the cup really moved
    assert not open_loop["is_success"]
    closed = _pour(closed_loop=True)
    assert not closed["infeasible"]
    assert closed["is_success"], closed["grains"]
    assert closed["waited"] > 0  # the pour waited for the bottle to reach the moved cup
