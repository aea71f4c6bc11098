"""amount-eval's commands and its results-page section: the fill x request grid, open and
closed loop, the totals with intervals and the estimator's line."""

import json

import pytest

from lerobot_particle.evaluation.errors import EvaluationError
from lerobot_particle.evaluation.registry import AMOUNT
from lerobot_particle.evaluation.report import write_report


def _trial(configuration, outcome, amount_outcome, error):
    return {"configuration": configuration, "seed": 0, "outcome": outcome,
            "amount": {"requested_share": 0.5, "requested_grains": 47.0, "in_cup": int(47 + error),
                       "error_grains": float(error), "error_share": error / 94, "outcome": amount_outcome}}


def test_the_registry_holds_the_16_cells_on_the_subset():
    assert len(AMOUNT) == 16 and {s.trials for s in AMOUNT.values()} == {1}
    cell = AMOUNT["f25_a75"]
    assert list(cell.flags) == ["--fill", "0.25", "--pour-amount", "0.75"]
    args = cell.grid_eval_args(seed=0, trials=1)
    assert args[:6] == ["--robot", "franka", "--protocol", "lifted", "--trials", "1"] and len(cell.configurations) == 12


def test_the_results_page_sets_the_closed_loop_beside_the_open_loop_per_cell(tmp_path):
    from lerobot_particle.evaluation.results_page import build_results_page

    runs, meta = tmp_path / "runs", {"seed": 0, "commit": "abc123", "machine": "x", "utc": "now"}
    write_report([{"configuration": "A1->C1", "seed": 0, "outcome": "perfect"}], runs / "franka_grid", meta)
    write_report([_trial("A1->C1", "fail", "met", 2.0), _trial("B1->A2", "fail", "over", 20.0)],
                 runs / "amount_f50_a50" / "closed", meta)
    write_report([_trial("A1->C1", "perfect", "over", 47.0), _trial("B1->A2", "infeasible", "met", 0.0)],
                 runs / "amount_f50_a50" / "open", meta)
    (runs / "cup_content.json").write_text(json.dumps({
        "test_episodes": 48, "test_seed": 1, "fit_seed": 0, "packing": 0.77, "packing_slope": 4.7e-4,
        "calibration_grain_volumes": [40.0, 80.0], "calibration_grains": [27.6, 54.2],
        "median_abs_error_grains_every_frame": 1.2, "frames": 5000, "p90_abs_error_grains_every_frame": 4.0,
        "median_abs_error_grains_settled": 0.8, "max_abs_error_grains_settled": 3.0, "commit": "abc123"}))
    page = build_results_page(runs)
    assert "## The amount asked (beyond the thesis, its 6.2)" in page
    row = next(line for line in page.splitlines() if line.startswith("| 50 % |"))
    assert row == "| 50 % | – (–) | 1/2 (0/2) | – (–) | – (–) |"  # the infeasible open trial meets nothing
    assert "- closed loop, every cell: 1/2 = 50.0 % [9.5–90.5], median |error| 11.0 grains" in page
    assert "- open loop, every cell: 0/2 = 0.0 %" in page
    assert "median error 1.20 grains over every frame" in page
    assert "(the calibration 40 → 27.6, 80 → 54.2 (grain volumes under the surface seen → grains) fitted on seed 0)" in page
    assert "`lerobot-particle amount-eval`: f25_a25" in page  # the cells not measured
    assert "The amount job's checkpoint" not in page
    # the checkpoint conditioned on the request gets a table of its own beside the main one
    write_report([_trial("A1->C1", "fail", "met", 1.0), _trial("B1->A2", "fail", "met", 3.0)],
                 runs / "amount_conditioned_f50_a50" / "open", {**meta, "policy_sha256": "f00dcafe1234"})
    page = build_results_page(runs)
    tables = page[page.index("## The amount asked"):]
    assert "**The main job's checkpoint, not conditioned on the amount" in tables
    assert "**The amount job's checkpoint" in tables and "checkpoint `f00dcafe`" in tables
    rows = [line for line in tables.splitlines() if line.startswith("| 50 % |")]
    assert rows == ["| 50 % | – (–) | 1/2 (0/2) | – (–) | – (–) |", "| 50 % | – (–) | – (2/2) | – (–) | – (–) |"]
    assert "overridden" not in tables
    # a setting handed to every trial (amount-eval --policy-override) is named beside the checkpoint;
    # the ones amount-eval always passes are not
    write_report([_trial("A1->C1", "fail", "met", 2.0)], runs / "amount_f50_a50" / "closed",
                 {**meta, "policy_overrides": {"replan_hz": 10.0, "protocol": "lifted", "amount_anticipation_s": 0}})
    tables = build_results_page(runs)
    assert "its settings overridden: `amount_anticipation_s=0`." in tables and "`replan_hz" not in tables


def test_amount_eval_refuses_unknown_cells_and_modes(tmp_path):
    from lerobot_particle.evaluation.experiments import run_amount_comparison

    with pytest.raises(EvaluationError, match="unknown split"):
        run_amount_comparison(str(tmp_path), only=["f10_a10"])
    with pytest.raises(EvaluationError, match="modes"):
        run_amount_comparison(str(tmp_path), modes=("closed_segmentation",))


def test_amount_eval_of_the_conditioned_checkpoint_names_the_job_that_makes_it(tmp_path):
    from lerobot_particle.evaluation.experiments import run_amount_comparison

    with pytest.raises(EvaluationError, match="--fills 0.25 0.5 0.75 1 --pour-amounts 0.25 0.5 0.75 1"):
        run_amount_comparison(str(tmp_path), conditioned=True)


def test_amount_eval_variants_add_their_flags_to_every_cell(tmp_path):
    """--variant: the reference reads the main job's prepared dataset, a Table 5.4 variant its switch;
    the cell's fill and request stay; an unknown name fails before anything runs."""
    from lerobot_particle.cli.experiments import AMOUNT_VARIANT_NAMES
    from lerobot_particle.evaluation.experiments import _grid_eval, amount_variant_split, run_amount_comparison
    from lerobot_particle.evaluation.registry import AMOUNT_VARIANTS

    assert tuple(sorted(AMOUNT_VARIANTS)) == AMOUNT_VARIANT_NAMES
    cell = AMOUNT["f25_a50"]
    assert amount_variant_split(cell, None) is cell
    reference = _grid_eval("ckpt", amount_variant_split(cell, "reference"), seed=0, trials=1, output=tmp_path / "r",
                           workers=None, ray_address=None, runs_dir=tmp_path)
    assert reference[reference.index("--nearest-demonstration") + 1] == str(tmp_path / "prepared")
    assert reference[reference.index("--fill") + 1] == "0.25" and reference[reference.index("--pour-amount") + 1] == "0.5"
    no_pour_point = _grid_eval("ckpt", amount_variant_split(cell, "no_pour_point"), seed=0, trials=1, output=tmp_path / "p",
                               workers=None, ray_address=None, runs_dir=tmp_path)
    assert no_pour_point[no_pour_point.index("--policy-override") + 1] == "pour_point_correction=[]"
    with pytest.raises(EvaluationError, match="variant 'no_model'"):
        run_amount_comparison(str(tmp_path), variant="no_model")


def test_the_results_page_sets_each_variant_beside_the_default_on_the_same_seeds(tmp_path):
    from lerobot_particle.evaluation.results_page import build_results_page

    runs, meta = tmp_path / "runs", {"seed": 0, "commit": "abc123", "machine": "x", "utc": "now"}
    write_report([{"configuration": "A1->C1", "seed": 0, "outcome": "perfect"}], runs / "franka_grid", meta)
    default = [_trial(c, "perfect", "met", 1.0) for c in ("A1->C1", "B1->A2", "A2->B1", "C2->B1")]
    write_report(default, runs / "amount_f50_a50" / "closed", meta)
    write_report([_trial(c, "perfect", "met", 0.0) for c in ("A1->C1", "B1->A2")], runs / "amount_f50_a75" / "closed", meta)
    reference = [_trial("A1->C1", "fail", "over", 30.0), _trial("B1->A2", "infeasible", "under", -47.0),
                 _trial("A2->B1", "fail", "under", -20.0), _trial("C2->B1", "perfect", "met", 2.0)]
    for i, t in enumerate(reference):
        t["seed"] = default[i]["seed"] = i
    write_report(default, runs / "amount_f50_a50" / "closed", meta)
    write_report(reference, runs / "amount_reference_f50_a50" / "closed", {**meta, "commit": "def456"})
    page = build_results_page(runs)
    section = page[page.index("## The amount asked"):]
    row = next(line for line in section.splitlines() if line.startswith("| reference: the nearest demonstrations replayed"))
    # the default on the variant's cell and seeds only (not f50_a75): 4/4 against 1/4
    assert "| 25.0 % [4.6–69.9] (1/4) | 100.0 % [51.0–100.0] (4/4) | no clear difference | 25.0 | 1 | `def456` |" in row
    assert "amount_reference" not in section.split("What each part earns")[0]  # the variant is no grid of its own


def test_the_cli_hands_the_variant_to_amount_eval(monkeypatch, tmp_path):
    from lerobot_particle.cli import main
    from lerobot_particle.evaluation import experiments

    seen = {}
    monkeypatch.setattr(experiments, "run_amount_comparison", lambda runs, **kw: seen.update(kw) or {})
    assert main(["amount-eval", "--runs", str(tmp_path), "--modes", "closed", "--variant", "reference"]) == 0
    assert seen["variant"] == "reference" and seen["modes"] == ("closed",)
    assert main(["amount-eval", "--runs", str(tmp_path)]) == 0 and seen["variant"] is None


def test_amount_eval_passes_policy_overrides_to_every_cell_and_refuses_a_malformed_one(monkeypatch, tmp_path, capsys):
    from lerobot_particle.cli import main
    from lerobot_particle.evaluation import experiments

    cmds = []
    monkeypatch.setattr(experiments, "main_job_checkpoint", lambda job: "ckpt")
    monkeypatch.setattr(experiments, "run_logged", lambda cmd, log: cmds.append(cmd) or 1.0)
    experiments.run_amount_comparison(str(tmp_path), only=["f25_a50"], policy_overrides=["amount_anticipation_s=0"])
    assert len(cmds) == 2  # open and closed
    for cmd in cmds:
        overrides = [cmd[i + 1] for i, arg in enumerate(cmd) if arg == "--policy-override"]
        assert "amount_anticipation_s=0" in overrides
    open_loop, closed_loop = ([a for a in cmd if a.startswith("replan_hz=")] for cmd in cmds)
    assert not open_loop and closed_loop
    cmds.clear()
    assert main(["amount-eval", "--runs", str(tmp_path), "--policy-override", "amount_anticipation_s"]) != 0
    assert "expected KEY=VALUE" in capsys.readouterr().err and not cmds
