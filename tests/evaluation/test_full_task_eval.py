"""grid-eval on the full task (gym_pour's Pour*Full-v0) with the real particle policy: the grasp from the
cloud, TCP + gripper actions, the hold in the trial record, what the full task refuses."""

import pytest

from lerobot_particle.evaluation.errors import EvaluationError
from lerobot_particle.evaluation.grid import GridEvalConfig, check_grid_config, grid_eval
from lerobot_particle.evaluation.trial import env_kwargs_for_policy, read_policy_config

GRID = {"configurations": ["A1->C1"], "trials": 1, "n_grains": 6, "episode_length": 60}


def test_the_full_task_acts_in_tcp_poses_with_sparse_observations(eval_checkpoint):
    config = read_policy_config(eval_checkpoint)
    config.protocol = "full"
    assert env_kwargs_for_policy(config) == {"action_frame": "world", "obs_every": 5}


def test_grid_eval_runs_the_full_task(eval_checkpoint, tmp_path):
    report = grid_eval(GridEvalConfig(policy_path=str(eval_checkpoint), **GRID), tmp_path, progress=False)
    meta, trial = report["meta"], report["trials"][0]
    assert meta["protocol"] == "full" and meta["env_id"] == "gym_pour/PourFrankaFull-v0"
    assert meta["policy_overrides"]["protocol"] == "full" and meta["start_lift_m"] == 0.0
    grasp = trial["grasp"]
    assert grasp["feasible"] and grasp["yaw_deg"] == pytest.approx(-90.0, abs=61)  # from the side away from the cup
    assert trial["hold"]["grasped"]  # the gripper closed on the bottle the policy found in its cloud
    assert {"placed_upright", "task_success", "bottle_tilt_deg"} <= set(trial)
    assert (trial["sim_fault"] != "") == (trial["outcome"] == "sim_fault")  # the fault found is named in the record
    assert "task_success" in report["summary"]


def test_the_full_task_refuses_what_it_cannot_run(eval_checkpoint, tmp_path):
    with pytest.raises(EvaluationError, match="closed loop"):
        grid_eval(GridEvalConfig(policy_path=str(eval_checkpoint), policy_overrides={"replan_hz": 5.0}, **GRID),
                  tmp_path, progress=False)
    with pytest.raises(EvaluationError, match="protocol 'welded'"):
        check_grid_config(GridEvalConfig(policy_path=str(eval_checkpoint), protocol="welded", **GRID))
