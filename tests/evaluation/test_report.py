import json
import math

from lerobot_particle.evaluation.report import per_configuration, summarize, table_5_3, write_report
from lerobot_particle.evaluation.stats import format_rate, wilson_interval


def trials():
    out = []
    for seed, outcome in enumerate(["perfect", "near", "fail", "infeasible"]):
        out.append({"configuration": "A1->C1", "seed": seed, "outcome": outcome})
    for seed, outcome in enumerate(["none", "near", "near", "perfect"]):
        out.append({"configuration": "C2->A1", "seed": seed, "outcome": outcome})
    return out


def test_success_rate_counts_only_executed_trials():
    s = summarize(trials())
    assert s["valid_trials"] == 7 and s["infeasible"] == 1
    assert s["success"] == 5 and math.isclose(s["success_rate"], 5 / 7)
    assert math.isclose(s["perfect_rate"], 2 / 7)


def test_every_success_rate_has_its_wilson_interval():
    s = summarize(trials())
    assert s["success_ci95"] == list(wilson_interval(5, 7))
    assert s["perfect_ci95"] == list(wilson_interval(2, 7))
    assert math.isclose(s["success_rate_all_trials"], 5 / 8) and s["success_all_trials_ci95"] == list(wilson_interval(5, 8))
    cell = per_configuration(trials())["A1->C1"]
    assert cell["success_ci95"] == list(wilson_interval(2, 3)) and cell["success_all_trials_ci95"] == list(wilson_interval(2, 4))
    empty = summarize([{"configuration": "A1->C1", "seed": 0, "outcome": "infeasible"}])
    assert all(math.isnan(x) for x in empty["success_ci95"])


def test_table_marks_infeasible_cells_and_totals():
    text = table_5_3(trials())
    row_a1 = next(line for line in text.splitlines() if line.startswith("A1"))
    assert "*" in row_a1
    assert " 25  25  25   0*" in row_a1
    assert "success 5/7 valid trials = 71.4 % [35.9–91.8] (95 % Wilson interval;" in text
    assert "all trials 5/8 = 62.5 % [30.6–86.3]" in text
    assert "nan" not in table_5_3([{"configuration": "A1->C1", "seed": 0, "outcome": "infeasible"}])


def test_write_report(tmp_path):
    report = write_report(trials(), tmp_path, {"seed": 0, "title": "test"})
    back = json.loads((tmp_path / "report.json").read_text())
    assert back["summary"] == report["summary"] and back["per_configuration"]["A1->C1"]["infeasible"] == 1
    assert back["per_configuration"]["C2->A1"]["success_ci95"] == list(wilson_interval(3, 4))
    assert (tmp_path / "heatmap.png").stat().st_size > 1000


def test_results_page_is_generated_from_reports(tmp_path):
    from lerobot_particle.evaluation.results_page import build_results_page

    write_report(trials(), tmp_path / "runs" / "franka_grid", {"seed": 3, "commit": "abc123", "machine": "x", "utc": "now"})
    page = build_results_page(tmp_path / "runs")
    assert "| Franka grid, lifted, 2 configurations x 4 | 71.4 % [35.9–91.8] (5/7) | 28.6 % | 1 | 62.5 % [30.6–86.3] (5/8) |" in page
    assert "66.2 %" in page and "`abc123`" in page and "| 3 |" in page


def test_results_page_without_reports_is_an_error(tmp_path):
    import pytest

    from lerobot_particle.evaluation.errors import EvaluationError
    from lerobot_particle.evaluation.results_page import build_results_page

    with pytest.raises(EvaluationError, match="no <split>/report.json"):
        build_results_page(tmp_path)


def test_results_page_sets_the_visual_baseline_beside_the_particle_policy(tmp_path):
    from lerobot_particle.evaluation.results_page import build_results_page

    runs = tmp_path / "runs"
    meta = {"seed": 0, "commit": "abc123", "machine": "x", "utc": "now"}
    write_report(trials(), runs / "franka_grid", meta)
    base = [{"configuration": "A1->C1", "seed": s, "outcome": o} for s, o in enumerate(["fail", "infeasible", "near", "none"])]
    write_report(base, runs / "visual_subset" / "baseline", {**meta, "policy_type": "diffusion"})
    write_report(trials(), runs / "visual_subset" / "particle", {**meta, "policy_type": "particle"})
    write_report(base, runs / "visual_background" / "baseline", {**meta, "policy_type": "diffusion"})
    page = build_results_page(runs)
    assert "## Visual baseline vs. particle policy" in page
    subset = next(line for line in page.splitlines() if line.startswith("| A->B, A->C, B->C subset"))
    # baseline: 1 success of 3 executed, 1 of 4 over all trials; particle: 5/7 and 5/8
    assert ("| diffusion | 33.3 % [6.1–79.2] (1/3) | 25.0 % [4.6–69.9] (1 inf.) | 71.4 % [35.9–91.8] (5/7) | "
            "62.5 % [30.6–86.3] (1 inf.) | no clear difference | 59.4 % | 72.2 % |") in subset
    assert subset.endswith("| 0 | `abc123` | – / – |")  # no wall_s in these reports
    background = next(line for line in page.splitlines() if line.startswith("| appearance: backdrop changed"))
    assert "| – | – |" in background  # the particle policy's report is missing there
    write_report(base, runs / "visual_subset" / "baseline", {**meta, "policy_type": "diffusion", "wall_s": 150.0,
                                                              "policy_overrides": {"num_inference_steps": 100}})
    subset = next(line for line in build_results_page(runs).splitlines() if line.startswith("| A->B, A->C, B->C subset"))
    assert subset.endswith("| 2.5 / – |")  # each evaluation's wall time, in minutes
    assert "| diffusion (num_inference_steps=100) |" in subset  # what the evaluation changed of the checkpoint


def test_results_page_calls_a_difference_only_where_the_intervals_do_not_overlap(tmp_path):
    from lerobot_particle.evaluation.results_page import build_results_page

    runs, meta = tmp_path / "runs", {"seed": 0, "commit": "abc123", "machine": "x", "utc": "now"}
    write_report(trials(), runs / "ablation_full", meta)  # 5/7
    write_report([{**t, "outcome": "fail"} for t in trials()],
                 runs / "ablation_no_rotation", meta)  # 0/8 on the same trials: [0, 32.4] vs [35.9, 91.8]
    write_report(trials()[::-1], runs / "ablation_single", meta)  # the same 5/7
    write_report([{"configuration": "A1->C1", "seed": s, "outcome": "none"} for s in range(8)],
                 runs / "visual_subset" / "baseline", {**meta, "policy_type": "diffusion"})
    write_report(trials(), runs / "visual_subset" / "particle", {**meta, "policy_type": "particle"})
    page = build_results_page(runs)
    lines = page.splitlines()
    assert "## Differences (95 % Wilson intervals)" in page
    no_rot = next(line for line in lines if line.startswith("| ablation: no rotation correction | ablation: full"))
    assert "| 0.0 % [0.0–32.4] (0/8) | 71.4 % [35.9–91.8] (5/7) | lower |" in no_rot  # valid trials
    # all trials: 0/8 against 5/8, [0, 32.4] and [30.6, 86.3] overlap
    assert no_rot.endswith("| 0.0 % [0.0–32.4] (0/8) | 62.5 % [30.6–86.3] (5/8) | no clear difference |")
    single = next(line for line in lines if line.startswith("| ablation: single inference | ablation: full"))
    assert single.endswith("| no clear difference |")
    subset = next(line for line in lines if line.startswith("| A->B, A->C, B->C subset"))
    assert "| particle higher |" in subset


def test_results_page_reads_archived_reports_without_intervals(tmp_path):
    """Reports written before the intervals (docs/results/archive/free_point_model/) get them from their counts."""
    from pathlib import Path

    from lerobot_particle.evaluation.results_page import build_results_page

    archive = Path(__file__).resolve().parents[2] / "docs" / "results" / "archive" / "free_point_model"
    runs = tmp_path / "runs"
    for name in ("franka_grid", "ablation_single", "visual_subset/baseline", "visual_subset/particle"):
        report = json.loads((archive / name / "report.json").read_text())
        for summary in (report["summary"], *report["per_configuration"].values()):
            for key in ("success_ci95", "perfect_ci95", "success_rate_all_trials", "success_all_trials_ci95"):
                summary.pop(key, None)  # as written before the intervals
        (runs / name).mkdir(parents=True)
        (runs / name / "report.json").write_text(json.dumps(report))
    page = build_results_page(runs)
    full = json.loads((runs / "franka_grid" / "report.json").read_text())["summary"]
    row = next(line for line in page.splitlines() if line.startswith("| Franka grid, lifted, 24 configurations x 4 |"))
    assert f"| {format_rate(full['success'], full['valid_trials'])} ({full['success']}/{full['valid_trials']}) |" in row
    assert f"| {format_rate(full['success'], full['trials'])} ({full['success']}/{full['trials']}) |" in row
    assert "[" in row and "nan" not in page
    assert "| ablation: single inference | Franka grid, lifted |" in page  # the same trial seeds


def test_comparable_reports_with_empty_cells_compare_equal(tmp_path):
    """A cell with no executed trial has NaN rates; two equal reports must still compare equal."""
    from lerobot_particle.evaluation.grid import comparable

    only_infeasible = [{"configuration": "A1->C1", "seed": 0, "outcome": "infeasible", "plan_s": 1.0, "episode_s": 2.0}]
    a = write_report(only_infeasible, tmp_path / "a", {"seed": 0, "wall_s": 1.0, "utc": "x", "execution": {"workers": 1}})
    b = write_report([{**only_infeasible[0], "plan_s": 3.0, "episode_s": 4.0}], tmp_path / "b",
                     {"seed": 0, "wall_s": 9.0, "utc": "y", "execution": {"workers": 2}})
    assert comparable(a) == comparable(b)
    assert comparable(json.loads((tmp_path / "a" / "report.json").read_text())) == comparable(b)
    c = write_report([{**only_infeasible[0], "outcome": "fail"}], tmp_path / "c", {"seed": 0})
    assert comparable(a) != comparable(c)


def test_results_page_sets_closed_loop_beside_open_loop(tmp_path):
    from lerobot_particle.evaluation.results_page import build_results_page

    runs, meta = tmp_path / "runs", {"seed": 0, "commit": "abc123", "machine": "x", "utc": "now", "wall_s": 120.0}
    grid = [{"configuration": c, "seed": s, "outcome": "perfect"} for c in ("A1->C1", "B2->A1") for s in range(4)]
    write_report(grid, runs / "franka_grid", meta)
    write_report(grid, runs / "loop_main" / "open", meta)
    write_report(grid, runs / "loop_main" / "closed", {**meta, "policy_overrides": {"replan_hz": 5.0}})
    shifted = [t for t in grid if t["configuration"] == "A1->C1"]
    write_report([{**t, "outcome": "none"} for t in shifted], runs / "loop_cup_shift" / "open", meta)
    write_report(shifted, runs / "loop_cup_shift" / "closed", {**meta, "policy_overrides": {"replan_hz": 5.0}})
    write_report([{**t, "outcome": "fail"} for t in shifted], runs / "loop_cup_shift" / "closed_segmentation",
                 {**meta, "policy_overrides": {"replan_hz": 5.0}})
    lines = build_results_page(runs).splitlines()
    assert "## Closed loop vs. open loop (beyond the thesis, its 6.3)" in lines
    cup = next(line for line in lines if line.startswith("| cup shifted 5 cm"))
    assert "| 0.0 % [0.0–49.0] (0/4) |" in cup and "| 100.0 % [51.0–100.0] (4/4) |" in cup
    assert "| closed higher |" in cup and "| 5.0 | 2.0 / 2.0 / 2.0 | 0 | `abc123` |" in cup  # [0, 49] vs [51, 100]
    assert cup.count("| 0.0 % [0.0–49.0] (0/4) |") == 2  # the segmentation-buffer closed loop beside them
    unperturbed = next(line for line in lines if line.startswith("| unperturbed, the same 1 configurations"))
    assert "(4/4)" in unperturbed


def test_results_page_sets_the_privileged_baseline_beside_the_particle_policy_on_the_same_trials(tmp_path):
    from lerobot_particle.evaluation.results_page import build_results_page

    runs, meta = tmp_path / "runs", {"seed": 0, "commit": "abc123", "machine": "x", "utc": "now"}
    grid = [{"configuration": c, "seed": s, "outcome": "perfect"} for c in ("A1->B1", "B2->A1") for s in range(4)]
    write_report(grid, runs / "franka_grid", meta)
    subset = [t for t in grid if t["configuration"] == "A1->B1"][:2]
    write_report([{**t, "outcome": "none"} for t in subset], runs / "visual_subset" / "privileged",
                 {**meta, "policy_type": "diffusion"})
    row = next(line for line in build_results_page(runs).splitlines() if line.startswith("| A->B, A->C, B->C subset")
               and "no report on the same seeds" in line)
    # privileged 0/2 against the particle policy's same 2 trials of the main grid (2/2): not resolved
    assert "| 0.0 % [0.0–65.8] (0/2) | 0 | 100.0 % [34.2–100.0] (2/2) | no clear difference |" in row
