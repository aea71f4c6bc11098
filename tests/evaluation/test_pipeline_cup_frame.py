"""A resumed main job must not train in another cup frame than its prepared data's."""

import pytest

from lerobot_particle.data.synthetic_dataset import make_synthetic_prepared_dataset
from lerobot_particle.evaluation.errors import EvaluationError
from lerobot_particle.pipeline import PipelineConfig, run_pipeline


def test_resume_refuses_prepared_data_of_another_cup_frame(tmp_path):
    (tmp_path / "raw").mkdir()
    make_synthetic_prepared_dataset(tmp_path / "prepared", n_demos=4, seed=0, repo_id="local/tiny")  # the mean frame
    with pytest.raises(EvaluationError, match=r"cup frame 'mean', not 'axis'; pass --cup-centre mean"):
        run_pipeline(PipelineConfig(output=str(tmp_path), resume=True, cup_centre="axis"))


def test_an_unknown_cup_frame_is_refused_before_anything_runs(tmp_path):
    with pytest.raises(EvaluationError, match="--cup-centre 'median'"):
        PipelineConfig(output=str(tmp_path), cup_centre="median")
