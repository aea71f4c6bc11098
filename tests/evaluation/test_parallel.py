"""The same grid on 1 process, 2 worker processes and a local Ray instance of 2 workers: the
same report, trial for trial (real MuJoCo episodes, a real ``lerobot-train`` checkpoint)."""

import importlib.util
import json

import pytest

from lerobot_particle.cli import main
from lerobot_particle.evaluation.grid import GridEvalConfig, comparable, grid_eval
from lerobot_particle.evaluation.seeds import trial_seed

GRID = {"protocol": "lifted", "configurations": ["B2->A1", "A1->C1"], "trials": 2, "n_grains": 6, "episode_length": 30}
CLI_GRID = ["--protocol", "lifted", "--configurations", "B2->A1", "A1->C1", "--trials", "2", "--grains", "6", "--episode-length", "30"]


@pytest.fixture(scope="module")
def serial_report(eval_checkpoint, tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("serial")
    grid_eval(GridEvalConfig(policy_path=str(eval_checkpoint), **GRID), out, progress=False)
    return json.loads((out / "report.json").read_text())


def test_serial_run_is_real_and_seeded_by_name(serial_report):
    trials = serial_report["trials"]
    assert [(t["configuration"], t["trial"]) for t in trials] == [("B2->A1", 0), ("B2->A1", 1), ("A1->C1", 0), ("A1->C1", 1)]
    assert [t["seed"] for t in trials] == [trial_seed(0, t["configuration"], t["trial"]) for t in trials]
    assert all(t["steps"] >= 1 and t["grains"]["total"] == 6 for t in trials)
    assert serial_report["meta"]["execution"] == {"backend": "serial", "workers": 1}


def test_a_configuration_alone_replays_its_trials(serial_report, eval_checkpoint, tmp_path):
    """A1->C1 evaluated alone: the same seed and the same episode as after B2->A1."""
    grid_eval(GridEvalConfig(policy_path=str(eval_checkpoint), **{**GRID, "configurations": ["A1->C1"], "trials": 1}),
              tmp_path, progress=False)
    alone = comparable(json.loads((tmp_path / "report.json").read_text()))["trials"]
    assert alone == [t for t in comparable(serial_report)["trials"] if t["configuration"] == "A1->C1"][:1]


@pytest.mark.slow
def test_two_worker_processes_give_the_same_report(serial_report, eval_checkpoint, tmp_path):
    assert main(["grid-eval", f"--policy.path={eval_checkpoint}", *CLI_GRID, "--workers", "2", "--output", str(tmp_path)]) == 0
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["meta"]["execution"] == {"backend": "processes", "workers": 2}
    assert comparable(report) == comparable(serial_report)
    assert (tmp_path / "table.txt").read_text().splitlines()[-1] == _table_total(serial_report)


@pytest.mark.skipif(importlib.util.find_spec("ray") is None,
                    reason="Ray is the optional 'ray' extra (pip install -e '.[ray]') and is not installed")
@pytest.mark.slow
def test_a_local_ray_instance_of_two_workers_gives_the_same_report(serial_report, eval_checkpoint, tmp_path):
    assert main(["grid-eval", f"--policy.path={eval_checkpoint}", *CLI_GRID, "--ray-address", "local", "--workers", "2",
                 "--output", str(tmp_path)]) == 0
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["meta"]["execution"] == {"backend": "ray", "workers": 2, "ray_address": "local"}
    assert comparable(report) == comparable(serial_report)


def _table_total(report: dict) -> str:
    from lerobot_particle.evaluation.report import table_5_3

    return table_5_3(report["trials"]).splitlines()[-1]
