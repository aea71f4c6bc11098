import json
import math

from lerobot_particle.evaluation.report import summarize, table_5_3, write_report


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


def test_table_marks_infeasible_cells_and_totals():
    text = table_5_3(trials())
    row_a1 = next(line for line in text.splitlines() if line.startswith("A1"))
    assert "*" in row_a1
    assert " 25  25  25   0*" in row_a1
    assert "success 5/7 valid trials = 71.4 %" in text


def test_write_report(tmp_path):
    report = write_report(trials(), tmp_path, {"seed": 0, "title": "test"})
    back = json.loads((tmp_path / "report.json").read_text())
    assert back["summary"] == report["summary"] and back["per_configuration"]["A1->C1"]["infeasible"] == 1
    assert (tmp_path / "heatmap.png").stat().st_size > 1000


def test_results_page_is_generated_from_reports(tmp_path):
    from lerobot_particle.evaluation.results_page import build_results_page

    write_report(trials(), tmp_path / "runs" / "franka_grid", {"seed": 3, "commit": "abc123", "machine": "x", "utc": "now"})
    page = build_results_page(tmp_path / "runs")
    assert "| Franka, 24 configurations x 4 trials | 71.4 % (5/7)" in page
    assert "66.2 %" in page and "`abc123`" in page and "| 3 |" in page


def test_results_page_without_reports_is_an_error(tmp_path):
    import pytest

    from lerobot_particle.evaluation.results_page import build_results_page

    with pytest.raises(FileNotFoundError, match="no <experiment>/report.json"):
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
    assert "| diffusion | 33.3 % (1/3) | 25.0 % (1 inf.) | 71.4 % (5/7) | 62.5 % (1 inf.) | 59.4 % | 72.2 % |" in subset
    background = next(line for line in page.splitlines() if line.startswith("| appearance: backdrop changed"))
    assert "| – | – |" in background  # the particle policy's report is missing there
