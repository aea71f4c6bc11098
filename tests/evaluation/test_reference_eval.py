"""The non-learned reference through grid-eval: the checkpoint's planner, the training demonstrations as candidates."""

import json

from lerobot_particle.cli import main
from lerobot_particle.evaluation import registry
from lerobot_particle.evaluation.experiments import _grid_eval


def test_grid_eval_runs_the_nearest_demonstration_reference(eval_checkpoint, tmp_path):
    prepared = eval_checkpoint.parents[3] / "data" / "tiny"  # the dataset the checkpoint was trained on
    out = tmp_path / "reference"
    assert main(["grid-eval", f"--policy.path={eval_checkpoint}", "--protocol", "lifted", "--configurations", "A2->C2",
                 "--trials", "1", "--grains", "6", "--episode-length", "15", "--nearest-demonstration", str(prepared),
                 "--output", str(out)]) == 0
    report = json.loads((out / "report.json").read_text())
    overrides = report["meta"]["policy_overrides"]
    assert overrides["generator"] == "nearest_demonstration" and overrides["reference_dataset"] == str(prepared.resolve())
    (trial,) = report["trials"]
    assert trial["configuration"] == "A2->C2" and trial["outcome"]


def test_the_reference_splits_name_the_main_jobs_prepared_dataset(tmp_path):
    for name in ("reference_full", "reference_grid", "reference_off_grid", "reference_kinova_row2_full", "reference_ur5e_full"):
        split = registry.EXPERIMENTS[name]
        cmd = _grid_eval("ckpt", split, seed=0, trials=4, output=tmp_path / name, workers=None, ray_address=None,
                         runs_dir=tmp_path)
        assert cmd[cmd.index("--nearest-demonstration") + 1] == str(tmp_path / "prepared")
        assert registry.PREPARED_PLACEHOLDER not in cmd
    assert "--position-jitter" in _grid_eval("ckpt", registry.EXPERIMENTS["reference_off_grid"], seed=0, trials=4,
                                             output=tmp_path, workers=None, ray_address=None, runs_dir=tmp_path)
