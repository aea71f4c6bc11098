"""Dataset pushes through LeRobot's push_to_hub against a local hub stub (offline)."""

import sys
from pathlib import Path

import numpy as np
import pytest
from demo_factory import synthetic_demo

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from hub_stub import HubStub, patched_endpoint

from lerobot_particle.data.hub import dataset_description, push_particle_dataset
from lerobot_particle.data.prepare import prepare_dataset
from lerobot_particle.data.raw import write_raw_dataset


@pytest.fixture
def datasets(tmp_path, camera):
    rng = np.random.default_rng(0)
    eps = [synthetic_demo(rng)[0] for _ in range(4)]
    write_raw_dataset(eps, tmp_path / "raw", "user/raw", objects={"bottle": 60, "cup": 40}, camera=camera,
                      source={"kind": "synthetic"}, fps=20)
    prepare_dataset(tmp_path / "raw", tmp_path / "prepared", "user/prepared", val_demos=1)
    return tmp_path / "raw", tmp_path / "prepared"


def test_push_both_datasets_with_format_cards(datasets, monkeypatch):
    from huggingface_hub import RepoCard

    raw, prepared = datasets
    monkeypatch.setattr(RepoCard, "validate", lambda self, repo_type=None: None)  # posts to a hard-coded hub URL
    with HubStub() as hub, patched_endpoint(monkeypatch, hub.endpoint):
        assert push_particle_dataset(raw, "user/raw") == "raw"
        assert push_particle_dataset(prepared, "user/prepared") == "prepared"
        files = hub.files
    for repo, extra in (("user/raw", "meta/particle_raw.json"), ("user/prepared", "meta/particle.json")):
        names = set(files[repo])
        assert {"meta/info.json", "README.md", extra} <= names, names
        assert any(n.startswith("data/") and n.endswith(".parquet") for n in names)
    card = files["user/prepared"]["README.md"].decode()
    assert "prepared particle-trajectory dataset" in card and "θ_rot" in card and "lerobot-particle" in card
    assert "raw particle-track dataset" in files["user/raw"]["README.md"].decode()


def test_description_of_a_non_particle_folder_is_an_error(tmp_path):
    from lerobot_particle.data import ParticleDataError

    with pytest.raises(ParticleDataError, match="not a particle dataset"):
        dataset_description(tmp_path)
