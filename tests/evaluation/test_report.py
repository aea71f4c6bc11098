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
