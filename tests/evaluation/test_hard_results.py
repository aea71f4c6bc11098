"""The results page's hard splits: each variant beside the default on its seeds, the obstacle
contacts counted, the provenance on every row."""

from lerobot_particle.evaluation.report import write_report
from lerobot_particle.evaluation.results_page import build_results_page


def _trials(outcomes, touched=None):
    trials = [{"configuration": f"A1->C{i % 2 + 1}", "seed": i, "outcome": o} for i, o in enumerate(outcomes)]
    for t, hit in zip(trials, touched or []):
        t["obstacle"] = {"kind": "box", "touched": hit}
    return trials


def test_the_hard_splits_set_each_variant_beside_the_default(tmp_path):
    runs = tmp_path / "runs"
    meta = {"seed": 0, "commit": "abc1234", "machine": "test machine", "utc": "now", "policy_sha256": "0123456789abcdef"}
    write_report(_trials(["perfect"]), runs / "franka_grid", meta)
    write_report(_trials(["perfect"] * 9 + ["fail"]), runs / "table_held_out", meta)
    write_report(_trials(["fail"] * 6 + ["infeasible"] * 4), runs / "reference_table_held_out", {**meta, "policy_sha256": None})
    write_report(_trials(["perfect", "fail", "infeasible"], touched=[False, True, False]), runs / "obstacle_box", meta)
    page = build_results_page(runs)

    assert "## The hard splits: what each part earns" in page and "Machine: test machine." in page
    table = page[page.index("### the whole table"):]
    default = next(line for line in table.splitlines() if "(the default)" in line)
    assert default.endswith("| – | – | 0 | `abc1234` | `01234567` |")
    reference = next(line for line in table.splitlines() if line.startswith("| reference"))
    assert "0/6" in reference and "| lower |" in reference and reference.endswith("| – | 0 | `abc1234` | – |")
    assert "table_held_out_single" in page[page.index("## Not measured on this checkpoint"):]
    box = page[page.index("### obstacle: box"):]
    assert next(line for line in box.splitlines() if "(the default)" in line).count("| 1/3 |") == 1
    assert "### obstacle: bottle" not in page  # a split whose default has no report is left off


def test_no_hard_split_reports_no_section(tmp_path):
    write_report(_trials(["perfect"]), tmp_path / "franka_grid", {"seed": 0, "commit": "abc", "machine": "x", "utc": "now"})
    assert "The hard splits" not in build_results_page(tmp_path)
