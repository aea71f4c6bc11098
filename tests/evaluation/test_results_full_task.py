"""The results page's full-task section: the split beside its lifted rows, the oracle's and the random actions' files."""

import json

from lerobot_particle.evaluation.report import summarize
from lerobot_particle.evaluation.results_full_task import full_task_section


def _trial(cfg, seed, outcome, placed=None, slip_deg=2.0):
    t = {"configuration": cfg, "seed": seed, "outcome": outcome}
    if placed is not None:
        t.update(placed_upright=placed, task_success=placed and outcome in ("perfect", "near"),
                 hold={"grasped": True, "slip_deg": slip_deg, "slip_m": 0.004})
    return t


def test_the_section_sets_the_full_task_beside_the_lifted_protocol(tmp_path):
    full = [_trial("A1->C1", 1, "perfect", True), _trial("A1->C1", 2, "near", False, 6.0),
            _trial("B1->A2", 3, "dropped", False), _trial("B1->A2", 4, "infeasible", False)]
    lifted = [_trial("A1->C1", 1, "perfect"), _trial("A1->C1", 2, "fail"), _trial("B1->A2", 3, "near"),
              _trial("B1->A2", 4, "perfect"), _trial("C1->A1", 5, "perfect")]
    reports = {"franka_full": {"summary": summarize(full), "trials": full},
               "franka_grid": {"summary": summarize(lifted), "trials": lifted}}
    s = summarize(full)
    assert s["counts"]["dropped"] == 1 and s["valid_trials"] == 3 and s["placed_upright_of_successes"] == 1
    assert s["task_success"] == 1
    infeasible_but_poured = dict(_trial("C1->A1", 9, "infeasible", True), task_success=True)
    assert summarize(full + [infeasible_but_poured])["task_success"] == 1  # a trial the arm could not finish: no task
    (tmp_path / "full_task_oracle_franka.json").write_text(json.dumps({
        "commit": "abc1234", "machine": {"cpu": "AMD EPYC"}, "seeds": [0, 1], "arms": {"franka": {"episodes": [
            {"configuration": "A1->C1", "task_success": True, "outcome": "perfect", "infeasible": "", "hold": {"slip_deg": 3.0}},
            {"configuration": "B1->A2", "task_success": False, "outcome": "infeasible", "infeasible": "joint_limit:joint6",
             "hold": {"slip_deg": 4.0}}]}}}))
    page = full_task_section(reports, tmp_path)
    row = next(line for line in page.splitlines() if line.startswith("| Franka grid, full task |"))
    assert "| 50.0 % " in row and "(2/4)" in row  # two pours of four trials
    assert "(1/2) |" in row  # put back upright: one of the two successful pours
    assert "| 1 | 0 | 0 | 1 |" in row  # dropped, knocked over, slipped, infeasible
    assert "(3/4, `franka_grid`)" in row  # the lifted protocol on the same four seeds, not its fifth trial
    oracle = next(line for line in page.splitlines() if line.startswith("| franka, grid |"))
    assert "(1/2)" in oracle and "B1->A2 (infeasible: joint_limit:joint6)" in oracle and "`abc1234`" in oracle
    (tmp_path / "full_task_sim_faults_franka.json").write_text(json.dumps({
        "commit": "abc1234", "machine": {"cpu": "AMD EPYC"}, "args": {"steps": 30, "protocol": "full"},
        "arms": {"franka": {"summary": {"sim_faults": 1, "episodes": 200, "episodes_with_wall_escape": 1}}},
        "speed": {"franka": {"x_real_time_wall": 1.9, "runs_wall": [1.9, 1.8, 2.0], "sim_s": 18.5}}}))
    page = full_task_section(reports, tmp_path)
    assert "| franka | 1 of 200 (30 actions each) | 1 |" in page and "| franka | full | 1.9 (1.9, 1.8, 2.0) | 18.5 |" in page
    assert full_task_section({"franka_grid": reports["franka_grid"]}) == ""  # no full-task split, no files: nothing
