"""The plugin's model and dataset cards, pushed offline to the local hub stub: install line, env,
formats read from the data, and measured results read from the checkpoint's own validation and
grid-evaluation files (a real validate run and a real MuJoCo grid trial), with their commits."""

import json
import shutil
import tomllib

import pytest
from hub_stub import HubStub, patched_endpoint  # tests/ is on sys.path (pytest inserts the folder of tests/conftest.py)
from policy_helpers import REPO

from lerobot_particle.data.hub import INSTALL, REPOSITORY_URL, push_particle_dataset
from lerobot_particle.policy import ParticleDiffusionPolicy
from lerobot_particle.policy.card import find_results, particle_model_card
from lerobot_particle.policy.checkpoint import push_particle_policy


@pytest.fixture(scope="module")
def checkpoint_with_results(trained_checkpoint, tiny_dataset, tmp_path_factory):
    """A copy of the trained checkpoint, validated and grid-evaluated into its own folder."""
    from lerobot_particle.evaluation.grid import GridEvalConfig, grid_eval
    from lerobot_particle.policy.validation import run_validation

    ckpt = tmp_path_factory.mktemp("card") / "pretrained_model"
    shutil.copytree(trained_checkpoint, ckpt)
    run_validation(ckpt, tiny_dataset, num_candidates=3, n_plots=0)  # default output: <ckpt>/validation
    grid_eval(GridEvalConfig(policy_path=str(ckpt), protocol="lifted", configurations=["B2->A1"], trials=1, n_grains=6, episode_length=30,
                             policy_overrides={"num_candidates": 3}), ckpt / "eval_franka", progress=False)
    return ckpt


def test_repository_url_is_the_project_url():
    urls = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["urls"]
    assert urls["Repository"] == REPOSITORY_URL and REPOSITORY_URL in INSTALL


def test_model_card_push_carries_install_env_output_and_measured_results(checkpoint_with_results, monkeypatch):
    from huggingface_hub import ModelCard

    ckpt = checkpoint_with_results
    results = find_results(ckpt)
    assert [p.relative_to(ckpt).as_posix() for p in results] == ["validation/validation.json", "eval_franka/report.json"]
    with HubStub() as hub, patched_endpoint(monkeypatch, hub.endpoint):
        push_particle_policy(ckpt, "user/particle-card")
        files = hub.files["user/particle-card"]
    assert {"config.json", "model.safetensors", "train_config.json", "policy_preprocessor.json", "policy_postprocessor.json",
            "README.md", "results/validation_validation.json", "results/eval_franka_report.json"} <= set(files)
    assert files["model.safetensors"] == (ckpt / "model.safetensors").read_bytes()  # the checkpoint, byte for byte
    card = files["README.md"].decode()
    assert INSTALL in card and "lerobot-rollout" not in card and "[More Information Needed]" not in card
    assert "lerobot-eval --policy.path=user/particle-card" in card and "--env.type=pour" in card
    assert "| action (to the env) | (7,) float32 | `relative_pose_wxyz`" in card
    # the numbers and commits come from the result files themselves
    from lerobot_particle.policy.card import metrics_table

    val = json.loads((ckpt / "validation" / "validation.json").read_text())
    assert metrics_table(val) in card and f"commit `{val['meta']['commit']}`" in card
    grid = json.loads((ckpt / "eval_franka" / "report.json").read_text())
    s = grid["summary"]
    assert f"Success {s['success']}/{s['valid_trials']} executed trials" in card and f"{s['trials']} trials" in card
    assert f"commit `{grid['meta']['commit']}`" in card
    params = sum(p.numel() for p in ParticleDiffusionPolicy.from_pretrained(ckpt).parameters())
    assert f"| parameters | {params:,} |" in card
    meta = ModelCard(card).data
    assert meta.library_name == "lerobot" and meta.pipeline_tag == "robotics" and meta.datasets == ["local/tiny"]
    assert "lerobot-particle" in meta.tags


def test_a_card_without_results_says_how_to_get_them(trained_checkpoint):
    card = str(particle_model_card(ParticleDiffusionPolicy.from_pretrained(trained_checkpoint), "local/tiny", results=[]))
    assert "No measured results are attached" in card and "lerobot-particle validate" in card


def test_a_foreign_result_file_is_a_clear_error(trained_checkpoint, tmp_path):
    from lerobot_particle.policy import ParticlePolicyError

    bad = tmp_path / "report.json"
    bad.write_text(json.dumps({"hello": 1}))
    with pytest.raises(ParticlePolicyError, match="neither a validation.json"):
        particle_model_card(ParticleDiffusionPolicy.from_pretrained(trained_checkpoint), results=[bad])


def test_lerobots_own_push_uses_the_plugin_card(checkpoint_with_results, monkeypatch):
    """``push_model_to_hub`` (what ``lerobot-train --policy.push_to_hub=true`` calls) writes this card."""
    from huggingface_hub import RepoCard
    from lerobot.configs.train import TrainPipelineConfig

    policy = ParticleDiffusionPolicy.from_pretrained(checkpoint_with_results)
    policy.config.repo_id = "user/particle-lerobot-push"
    policy.config.pretrained_path = checkpoint_with_results
    monkeypatch.setattr(RepoCard, "validate", lambda self, repo_type=None: None)  # posts to huggingface.co
    with HubStub() as hub, patched_endpoint(monkeypatch, hub.endpoint):
        policy.push_model_to_hub(TrainPipelineConfig.from_pretrained(checkpoint_with_results))
        card = hub.files["user/particle-lerobot-push"]["README.md"].decode()
    assert INSTALL in card and "**Validation**" in card and "lerobot-rollout" not in card


def test_dataset_card_of_a_prepared_dataset(tiny_dataset, monkeypatch):
    from huggingface_hub import RepoCard

    monkeypatch.setattr(RepoCard, "validate", lambda self, repo_type=None: None)
    with HubStub() as hub, patched_endpoint(monkeypatch, hub.endpoint):
        assert push_particle_dataset(tiny_dataset, "user/tiny_prepared") == "prepared"
        files = hub.files["user/tiny_prepared"]
    assert {"meta/particle.json", "validation/meta/info.json"} <= set(files)  # the validation split travels along
    card = files["README.md"].decode()
    assert "[More Information Needed]" not in card and INSTALL in card and REPOSITORY_URL in card
    info = json.loads((tiny_dataset / "meta" / "info.json").read_text())
    for key in ("observation.particles.bottle", "observation.particles.cup", "action"):
        ft = info["features"][key]
        assert f"| `{key}` | {ft['dtype']} ({', '.join(map(str, ft['shape']))}) |" in card
    particle = json.loads((tiny_dataset / "meta" / "particle.json").read_text())
    assert f"commit `{particle['written_by']['commit']}`" in card
    assert "**9 training samples**" in card and "**3 validation samples**" in card
    assert "--dataset.repo_id=user/tiny_prepared" in card
