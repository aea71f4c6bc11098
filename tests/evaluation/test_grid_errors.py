"""Bad grid-eval / experiments / baseline-eval input: one typed line on stderr and exit 2."""

import pytest

from lerobot_particle.cli import main
from lerobot_particle.evaluation.errors import EvaluationError
from lerobot_particle.evaluation.grid import GridEvalConfig, check_grid_config


@pytest.mark.parametrize(("args", "message"), [
    (["--trials", "0"], "trials (per configuration) must be a positive integer, got 0"),
    (["--trials", "-3"], "got -3"),
    (["--policy-override", "bogus=1"], "policy override 'bogus': ParticleDiffusionConfig has no field 'bogus'"),
    (["--policy-override", "num_candidate=3"], "did you mean num_candidates?"),
    (["--policy-override", "num_candidates=abc"], "ParticleDiffusionConfig.num_candidates is of type int"),
    (["--policy-override", "num_candidates"], "expected KEY=VALUE"),
    (["--configurations", "A1->Z9"], "unknown configuration 'A1->Z9'; valid: A1->B1"),
    (["--configurations"], "no configurations given"),
    (["--configurations", "A1->C1", "a1-c1"], "given more than once: A1->C1"),
    (["--workers", "0"], "workers must be a positive integer, got 0"),
    (["--workers", "-2"], "workers must be a positive integer, got -2"),
    (["--episode-length", "0"], "episode length must be a positive integer"),
    (["--cup-shift", "{offset"], "cup_shift='{offset' is not JSON"),
    (["--cup-shift", '{"offset_m": [0.5, 0], "at": "tilt_onset"}'], "the shift must be at most 0.15 m long"),
    (["--cup-shift", '{"offset_m": [0.05, 0]}'], "missing ['at']"),
    (["--grasp-slip", '{"offset_m": [0, 0, 0.1], "rotation_deg": [0, 0, 0], "at": 5}'], "grasp_slip['offset_m']"),
    (["--grasp-slip", '{"offset_m": [0, 0, 0], "rotation_deg": [0, 0, 0], "at": -1}'], "it must be a step index"),
    (["--first-frame-noise", "-1"], "first_frame_noise=-1.0 is invalid"),
    (["--position-jitter", "0.5"], "position_jitter_m=0.5 (float) is invalid: it must be a number in [0.0, 0.1]"),
    (["--policy-override", "replan_hz=-2"], "replan_hz: expected 0 (open loop) up to control_hz"),
    (["--policy-override", "replan_hz=50"], "replan_hz: expected 0 (open loop) up to control_hz"),
    (["--nearest-demonstration", "no/such/folder"], "no meta/particle.json there; pass the prepared dataset"),
    (["--policy-override", "generator=nearest_demonstration"], "pass reference_dataset=PATH"),
    (["--placement", "table", "--configurations", "A1->C1"], "leave out --configurations A1->C1"),
    (["--placement", "table_held_out", "--position-jitter", "0.05"], "--placement table_held_out has none"),
])
def test_grid_eval_rejects_bad_input(eval_checkpoint, tmp_path, capsys, args, message):
    out = tmp_path / "out"
    assert main(["grid-eval", f"--policy.path={eval_checkpoint}", "--protocol", "lifted", *args, "--output", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("lerobot-particle grid-eval: error: ") and message in err
    assert not out.exists()  # nothing ran


def test_the_errors_are_value_errors_before_anything_is_loaded():
    with pytest.raises(EvaluationError, match="trials"):
        check_grid_config(GridEvalConfig(policy_path="/nonexistent", trials=0))
    with pytest.raises(ValueError, match="robot 'ur5'"):
        check_grid_config(GridEvalConfig(policy_path="/nonexistent", robot="ur5"))
    assert check_grid_config(GridEvalConfig(policy_path="/nonexistent", configurations=["b2-a1"])) == ["B2->A1"]


@pytest.mark.parametrize(("args", "message"), [
    (["experiments", "--runs", "RUNS", "--trials", "0"], "trials (per configuration) must be a positive integer"),
    (["experiments", "--runs", "RUNS", "--workers", "0"], "workers must be a positive integer"),
    (["experiments", "--runs", "RUNS", "--only", "ablation_ful"], "unknown experiment(s) ['ablation_ful']"),
    (["baseline-eval", "--runs", "RUNS", "--baseline", "x", "--workers", "-1"], "workers must be a positive integer"),
    (["baseline-eval", "--runs", "RUNS", "--baseline", "x", "--trial-scale", "0"], "trial scale must be a positive"),
])
def test_experiments_and_baseline_eval_check_their_options_first(tmp_path, capsys, args, message):
    args = [str(tmp_path) if a == "RUNS" else a for a in args]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
