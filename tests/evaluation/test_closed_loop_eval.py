"""grid-eval runs the closed-loop particle policy and the perturbations: observations at the
loop's rate, the servo's record, the perturbation's firing, the same report from the same seed."""

from lerobot_particle.evaluation.grid import GridEvalConfig, comparable, grid_eval
from lerobot_particle.evaluation.trial import env_kwargs_for_policy, read_policy_config

GRID = {"protocol": "lifted", "configurations": ["A1->C1"], "trials": 1, "n_grains": 6, "episode_length": 12,
        "perturbations": {"cup_shift": {"offset_m": [0.05, 0.0], "at": 3}}}


def test_the_loop_rate_sets_the_observation_rate(eval_checkpoint):
    config = read_policy_config(eval_checkpoint)
    assert env_kwargs_for_policy(config)["obs_every"] == 0  # open loop: the first frame only
    config.replan_hz = 5.0
    assert env_kwargs_for_policy(config)["obs_every"] == 2  # 10 Hz control, 5 Hz loop


def test_grid_eval_closed_loop_with_a_cup_shift(eval_checkpoint, tmp_path):
    cfg = GridEvalConfig(policy_path=str(eval_checkpoint), policy_overrides={"replan_hz": 10.0}, **GRID)
    report = grid_eval(cfg, tmp_path / "a", progress=False)
    assert report["meta"]["env_kwargs"]["obs_every"] == 1
    assert report["meta"]["perturbations"] == GRID["perturbations"]
    trial = report["trials"][0]
    assert trial["perturbations"]["cup_shift"] == {"step": 3, "trigger": "step 3"}
    assert isinstance(trial["servo_waited_steps"], int)
    again = grid_eval(cfg, tmp_path / "b", progress=False)
    assert comparable(again) == comparable(report)  # seeded: the closed loop replays exactly


def test_open_loop_records_no_servo(eval_checkpoint, tmp_path):
    report = grid_eval(GridEvalConfig(policy_path=str(eval_checkpoint), **GRID), tmp_path, progress=False)
    assert "servo_waited_steps" not in report["trials"][0]


def test_plan_at_first_tick_holds_then_plans_from_a_fresh_frame(eval_checkpoint, tmp_path):
    overrides = {"replan_hz": 5.0, "plan_at_first_tick": True}
    report = grid_eval(GridEvalConfig(policy_path=str(eval_checkpoint), policy_overrides=overrides, **GRID), tmp_path,
                       progress=False)
    trial = report["trials"][0]
    assert trial["planner_feasible"] is not None  # the plan made at the first tick is the one recorded
    assert isinstance(trial["servo_waited_steps"], int)


def test_grid_eval_asked_for_part_of_the_content_watches_the_cup(eval_checkpoint, tmp_path):
    """--fill / --pour-amount: the env adds the camera above the cup; the closed loop watches it and the
    report grades the amount of every trial."""
    cfg = GridEvalConfig(policy_path=str(eval_checkpoint), policy_overrides={"replan_hz": 10.0}, protocol="lifted",
                         configurations=["A1->C1"], trials=1, fill=0.25, pour_amount=0.5, episode_length=20)
    report = grid_eval(cfg, tmp_path, progress=False)
    assert report["meta"]["fill"] == 0.25 and report["meta"]["pour_amount"] == 0.5
    trial = report["trials"][0]
    assert trial["amount"]["requested_grains"] == 0.5 * 47 and trial["fill"] == 47 / 189
    assert isinstance(trial["servo_held_steps"], int)
    assert trial["pour_ended_at"] is None or isinstance(trial["pour_ended_at"], int)
    summary = report["summary"]
    assert summary["amount_met"] in (0, 1) and summary["amount_met_all_trials_ci95"][0] >= 0.0
