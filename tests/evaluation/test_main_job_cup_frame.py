"""A resumed main job must not train in another cup frame than its prepared data's, nor reuse a
checkpoint trained about another rigid reference."""

import pytest

from lerobot_particle.data.synthetic_dataset import make_synthetic_prepared_dataset
from lerobot_particle.evaluation.errors import EvaluationError
from lerobot_particle.evaluation.main_job import MainJobConfig, run_main_job


def test_resume_refuses_prepared_data_of_another_cup_frame(tmp_path):
    (tmp_path / "raw").mkdir()
    make_synthetic_prepared_dataset(tmp_path / "prepared", n_demos=4, seed=0, repo_id="local/tiny")  # the mean frame
    with pytest.raises(EvaluationError, match=r"cup frame 'mean', not 'axis'; pass --cup-centre mean"):
        run_main_job(MainJobConfig(output=str(tmp_path), resume=True, cup_centre="axis"))


def test_an_unknown_cup_frame_is_refused_before_anything_runs(tmp_path):
    with pytest.raises(EvaluationError, match="--cup-centre 'median'"):
        MainJobConfig(output=str(tmp_path), cup_centre="median")


def test_resume_refuses_a_checkpoint_trained_about_another_rigid_reference(tmp_path):
    import json

    (tmp_path / "raw").mkdir()
    make_synthetic_prepared_dataset(tmp_path / "prepared", n_demos=4, seed=0, repo_id="local/tiny")
    checkpoint = tmp_path / "train" / "checkpoints" / "last" / "pretrained_model"
    checkpoint.mkdir(parents=True)
    (checkpoint / "config.json").write_text(json.dumps({"type": "particle", "cup_centre": "mean"}))  # before the option
    with pytest.raises(EvaluationError, match=r"rigid_reference 'centroid', not 'axis'; pass --rigid-reference centroid"):
        run_main_job(MainJobConfig(output=str(tmp_path), resume=True, cup_centre="mean", rigid_reference="axis"))
    with pytest.raises(EvaluationError, match="--rigid-reference 'tip'"):
        MainJobConfig(output=str(tmp_path), rigid_reference="tip")
