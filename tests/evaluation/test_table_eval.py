"""The whole table through grid-eval and the experiment runner: one configuration, "table", each trial
on its own drawn placement; the splits evaluate the table job's checkpoint and dataset."""

import json

import pytest

from lerobot_particle.cli import main
from lerobot_particle.evaluation import registry
from lerobot_particle.evaluation.errors import EvaluationError
from lerobot_particle.evaluation.experiments import _grid_eval, job_folder
from lerobot_particle.evaluation.report import TABLE_CONFIGURATION


def test_grid_eval_on_the_held_out_corner_draws_a_placement_per_trial(eval_checkpoint, tmp_path):
    from gym_pour import placement

    assert TABLE_CONFIGURATION == placement.TABLE_CONFIGURATION
    out = tmp_path / "held_out"
    assert main(["grid-eval", f"--policy.path={eval_checkpoint}", "--protocol", "lifted", "--placement", "table_held_out",
                 "--trials", "2", "--grains", "6", "--episode-length", "12", "--output", str(out)]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["meta"]["placement"] == "table_held_out" and list(report["per_configuration"]) == ["table"]
    cups = [t["placement"]["cup_xy_m"] for t in report["trials"]]
    assert len({tuple(c) for c in cups}) == 2  # every trial its own placement
    assert all(placement.in_region(c, placement.HELD_OUT_REGION_M) for c in cups)
    assert (out / "heatmap.png").stat().st_size > 0 and "table placements:" in (out / "table.txt").read_text()


def test_the_table_splits_evaluate_the_table_job(tmp_path):
    with pytest.raises(EvaluationError, match="main-job --placement table --output .*table_job"):
        job_folder(tmp_path, registry.TABLE_JOB)
    job = tmp_path / registry.TABLE_JOB
    cmd = _grid_eval("ckpt", registry.EXPERIMENTS["reference_table_held_out"], seed=0, trials=4, output=tmp_path / "x",
                     workers=None, ray_address=None, runs_dir=job)
    assert cmd[cmd.index("--nearest-demonstration") + 1] == str(job / "prepared")
    assert cmd[cmd.index("--trials") + 1] == "4" and cmd[cmd.index("--placement") + 1] == "table_held_out"
    for name, split in registry.HARD_TABLE.items():
        assert split.trials == registry.TABLE_TRIALS and "--placement" in split.flags
        assert split.job == (None if name == "table_held_out_grid_model" else registry.TABLE_JOB)
        assert name in registry.RESULT_ROWS
