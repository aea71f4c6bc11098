"""ParticleDiffusionConfig: registration, LeRobot hooks, the two shipped configs."""

import json
import math
from pathlib import Path

import pytest
from lerobot.configs import PreTrainedConfig

import lerobot_policy_particle  # noqa: F401  the discovery shim registers the policy
from lerobot_particle.policy import ParticleDiffusionConfig, ParticlePolicyError

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def test_registered_as_particle():
    assert "particle" in PreTrainedConfig.get_known_choices()
    assert PreTrainedConfig.get_choice_class("particle") is ParticleDiffusionConfig


def test_sample_episode_indices():
    cfg = ParticleDiffusionConfig(horizon=100)
    assert cfg.action_delta_indices is None  # the stored action is the whole (T, N, 3) track
    assert cfg.observation_delta_indices is None and cfg.reward_delta_indices is None
    assert cfg.drop_n_last_frames == 0  # one frame per sample-episode


def test_presets_are_adam_with_cosine_warmup():
    cfg = ParticleDiffusionConfig(optimizer_lr=1e-4)
    opt, sched = cfg.get_optimizer_preset(), cfg.get_scheduler_preset()
    assert opt.type == "adam_fused" and opt.lr == pytest.approx(1e-4)
    assert sched.name == "cosine" and sched.num_warmup_steps == 500
    import torch

    params = [torch.nn.Parameter(torch.ones(3))]
    assert opt.build(params).defaults["fused"] is True  # torch's fused kernel, the same Adam update
    plain = ParticleDiffusionConfig(optimizer_fused=False).get_optimizer_preset()
    assert plain.type == "adam" and not plain.build(params).defaults.get("fused")


def _policy_fields(name):
    return json.loads((CONFIGS / name).read_text())["policy"]


def test_thesis_config_is_appendix_a():
    fields = {k: v for k, v in _policy_fields("particle_thesis.json").items() if k != "type"}
    cfg = ParticleDiffusionConfig(**fields)
    assert cfg.backbone == "unet2d"
    assert list(cfg.down_block_types) == ["CrossAttnDownBlock2D"] * 3 + ["DownBlock2D"]
    assert list(cfg.up_block_types) == ["UpBlock2D"] + ["CrossAttnUpBlock2D"] * 3
    assert list(cfg.block_out_channels) == [64, 128, 256, 256] and cfg.layers_per_block == 2 and cfg.dropout == 0.1
    assert (cfg.noise_scheduler_type, cfg.num_train_timesteps, cfg.beta_schedule) == ("DDIM", 1000, "scaled_linear")
    assert (cfg.beta_start, cfg.beta_end, cfg.prediction_type, cfg.num_inference_steps) == (1e-4, 0.02, "epsilon", 50)
    assert (cfg.n_particles, cfg.horizon, cfg.optimizer_lr) == (25, 100, 1e-4)
    assert json.loads((CONFIGS / "particle_thesis.json").read_text())["batch_size"] == 16
    # beyond the thesis, off in its preset: the pour-point correction and the planner's clearances
    assert cfg.pour_point_correction == ()
    assert cfg.feasibility_target_clearance_m is None and cfg.feasibility_floor_clearance_m is None


def test_cpu_config_is_the_default():
    fields = {k: v for k, v in _policy_fields("particle_cpu.json").items() if k != "type"}
    default = ParticleDiffusionConfig()
    for k, v in fields.items():
        got = getattr(default, k)
        assert (list(got) if isinstance(got, tuple) else got) == v, k


@pytest.mark.parametrize("bad", [{"backbone": "transformer"}, {"noise_scheduler_type": "Euler"},
                                 {"action_representation": "joint_angles"}, {"horizon": 30},
                                 {"condition_dropout_prob": 1.5}, {"feasibility_arm": "ur10"},
                                 {"feasibility_arm": "/no/such/arm.urdf"}, {"feasibility_spin_axis": "hand"},
                                 {"feasibility_floor_clearance_m": -0.1}, {"pour_point_correction": ["tilt"]}])
def test_bad_config_is_a_clear_error(bad):
    with pytest.raises(ParticlePolicyError):
        ParticleDiffusionConfig(**bad)


def test_pour_point_correction_takes_labels():
    assert ParticleDiffusionConfig(pour_point_correction="pour").pour_point_correction == ("pour",)
    assert ParticleDiffusionConfig(pour_point_correction=["pour", "pick"]).pour_point_correction == ("pour", "pick")
    assert ParticleDiffusionConfig(pour_point_correction=[]).pour_point_correction == ()


def test_validate_features_names_the_missing_particles():
    from lerobot.configs.types import FeatureType, PolicyFeature

    cfg = ParticleDiffusionConfig(input_features={"observation.state": PolicyFeature(FeatureType.STATE, (7,))})
    with pytest.raises(ParticlePolicyError, match="observation.particles.bottle"):
        cfg.validate_features()


def test_cosine_schedule_option():
    cfg = ParticleDiffusionConfig(beta_schedule="squaredcos_cap_v2")
    from lerobot_particle.policy.modeling_particle import make_noise_scheduler

    sched = make_noise_scheduler(cfg)
    assert sched.config.beta_schedule == "squaredcos_cap_v2"
    assert math.isclose(float(sched.alphas_cumprod[0]), 1.0, abs_tol=1e-3)
