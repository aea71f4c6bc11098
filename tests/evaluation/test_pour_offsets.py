"""Where the opening pours: grid-eval records the executed and the planned offsets, human-eval
runs the scripted demonstrator on the same seeds, the results page sets them side by side."""

import json
import math

import numpy as np
import pytest

from lerobot_particle.cli import main
from lerobot_particle.evaluation.errors import EvaluationError
from lerobot_particle.evaluation.grid import GridEvalConfig, grid_eval, trial_tasks
from lerobot_particle.evaluation.pour_offsets import OFFSET_FIELDS, human_eval, offset_summary
from lerobot_particle.evaluation.results_page import build_results_page


def test_grid_eval_records_executed_and_planned_offsets(eval_checkpoint, tmp_path):
    cfg = GridEvalConfig(policy_path=str(eval_checkpoint), protocol="lifted", configurations=["A2->C2"], trials=1, n_grains=6,
                         episode_length=15)
    trial = grid_eval(cfg, tmp_path, progress=False)["trials"][0]
    executed, planned = trial["pour_geometry"], trial["plan_pour_geometry"]
    for geo in (executed, planned):
        assert set(OFFSET_FIELDS) <= set(geo) and all(math.isfinite(geo[k]) for k in OFFSET_FIELDS)
    assert 0 <= executed["step"] <= trial["steps"]
    # the plan's poses start at the observed bottle: its first pose is the start, untilted
    assert planned["tilt_deg"] >= 0.0


def test_human_eval_runs_the_demonstrator_on_the_grid_seeds(tmp_path):
    report = human_eval(tmp_path / "h", configurations=["A1->C1"], trials=1, n_grains=10, progress=False)
    (record,) = report["trials"]
    assert record["seed"] == trial_tasks(0, ["A1->C1"], 1)[0].seed  # the grid-eval trial seed
    geo = record["pour_geometry"]
    assert geo["tilt_deg"] > 110  # the demonstrator pours at 120-150 degrees
    assert geo["above_rim_m"] == pytest.approx(record["demo_pour_height_m"], abs=0.006)
    assert report["meta"]["robot"] == "human" and (tmp_path / "h" / "report.json").is_file()
    with pytest.raises(EvaluationError, match="trials"):
        human_eval(tmp_path / "x", trials=0, progress=False)
    with pytest.raises(EvaluationError, match="unknown configuration"):
        human_eval(tmp_path / "x", configurations=["A1->A1"], progress=False)


def test_human_eval_cli_reports_bad_input_in_one_line(tmp_path, capsys):
    assert main(["human-eval", "--output", str(tmp_path / "o"), "--grains", "0"]) == 2
    err = capsys.readouterr().err
    assert "lerobot-particle human-eval: error: grains must be a positive integer, got 0" in err
    assert not (tmp_path / "o").exists()


def _trial(above: float, along: float, success: bool, key: str = "pour_geometry") -> dict:
    geo = {"tilt_deg": 130.0, "above_rim_m": above, "along_pour_m": along, "lateral_m": 0.0, "toward_robot_m": 0.01,
           "radial_m": abs(along), "step": 40}
    return {"configuration": "A1->C1", "seed": 1, "outcome": "perfect" if success else "fail", "is_success": success,
            key: geo}


def test_offset_summary_splits_by_success():
    trials = [_trial(0.02, -0.01, True), _trial(0.04, -0.02, True), _trial(0.08, 0.03, False), {"is_success": False}]
    s = offset_summary(trials)
    assert s["all"]["n"] == 3 and s["success"]["n"] == 2 and s["failure"]["n"] == 1
    assert s["all"]["above_rim_m"]["median"] == pytest.approx(0.04)
    assert s["success"]["above_rim_m"]["q25"] == pytest.approx(np.percentile([0.02, 0.04], 25))
    assert s["failure"]["along_pour_m"]["median"] == pytest.approx(0.03)
    assert offset_summary(trials, "plan_pour_geometry") is None


def test_results_page_sets_the_arms_beside_the_demonstrator(tmp_path):
    def write(name, trials, seed=0):
        (tmp_path / name).mkdir()
        (tmp_path / name / "report.json").write_text(json.dumps(
            {"meta": {"seed": seed, "commit": "abc"}, "summary": {}, "trials": trials}))

    write("human_pours", [_trial(0.04, -0.01, True), _trial(0.05, -0.02, True)])
    grid = [{**_trial(0.07, 0.0, False), **_trial(0.065, 0.01, False, "plan_pour_geometry")},
            {**_trial(0.045, -0.01, True), **_trial(0.05, 0.0, True, "plan_pour_geometry")}]
    from lerobot_particle.evaluation.report import summarize

    (tmp_path / "franka_grid").mkdir()
    (tmp_path / "franka_grid" / "report.json").write_text(json.dumps(
        {"meta": {"seed": 0, "commit": "abc"}, "summary": summarize(grid), "trials": grid}))
    page = build_results_page(tmp_path)
    section = page.split("## Where the opening pours", 1)[1]
    assert "| scripted human (the training data's demonstrator), demonstrated | 2 | 130.0 [130.0 – 130.0] | 4.5 [4.2 – 4.8]" in section
    assert "| Franka grid, executed | 2 |" in section and "| Franka grid, planned | 2 |" in section
    assert "| Franka grid, planned (failures)" not in section
    assert "| Franka grid, executed (failures) | 1 | 130.0 [130.0 – 130.0] | 7.0 [7.0 – 7.0]" in section
