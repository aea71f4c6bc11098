"""Pre- and post-processors of the particle policy (LeRobot processor pipelines)."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.configs.types import NormalizationMode
from lerobot.processor import (
    AddBatchDimensionProcessorStep,
    DeviceProcessorStep,
    NormalizerProcessorStep,
    PolicyAction,
    PolicyProcessorPipeline,
    RenameObservationsProcessorStep,
    UnnormalizerProcessorStep,
)
from lerobot.processor.factory import make_policy_processor_pipelines

from .configuration_particle import ParticleDiffusionConfig
from .errors import ParticlePolicyError


def _check_identity(config: ParticleDiffusionConfig) -> None:
    modes = {str(k): NormalizationMode(v) for k, v in (config.normalization_mapping or {}).items()}
    other = {k: v.value for k, v in modes.items() if v is not NormalizationMode.IDENTITY}
    if other:
        raise ParticlePolicyError(
            f"normalization_mapping: the particle policy normalises itself (bounds in its safetensors); every feature "
            f"type must be IDENTITY, got {other}; drop --policy.normalization_mapping")


def make_particle_pre_post_processors(
    config: ParticleDiffusionConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """Constructs the pre-processor and post-processor pipelines of the particle policy.

    The pre-processing pipeline, LeRobot's default step order:
    1. Renames features (identity unless a rename map is given at load time).
    2. Adds a batch dimension to unbatched inputs.
    3. Moves the data to ``config.device``.
    4. ``normalizer_processor`` with the IDENTITY ``normalization_mapping``: leaves every tensor as is.

    The post-processing pipeline: ``unnormalizer_processor`` (IDENTITY, a no-op), then to the CPU.

    The two no-op steps are there because ``lerobot-train --resume=true`` and
    ``--policy.path=<checkpoint>`` pass overrides for them by name; they hold no statistics.
    Normalisation to [-1, 1] (thesis 4.3.1) and the cup frame are applied by the policy itself
    with the bounds saved in its ``model.safetensors`` (``statistics.bounds_low`` /
    ``bounds_high``), because (a) the training-time augmentation (rotation about the vertical
    through the cup, isotropic scaling) must act on metres in the cup frame before
    normalisation, (b) planning needs the cup centre to return world poses, and (c) in
    ``lerobot-eval`` the policy's output feature becomes the env's (7,) pose action, which a
    dataset-stats unnormaliser for the (T, N, 3) particle action would corrupt.
    ``dataset_stats`` is accepted for LeRobot's factory signature and unused here.
    """
    del dataset_stats  # the policy holds its own bounds
    _check_identity(config)
    features = {**(config.input_features or {}), **(config.output_features or {})}
    return make_policy_processor_pipelines(
        input_steps=[
            RenameObservationsProcessorStep(rename_map={}),
            AddBatchDimensionProcessorStep(),
            DeviceProcessorStep(device=config.device),
            NormalizerProcessorStep(features=features, norm_map=config.normalization_mapping),
        ],
        output_steps=[
            UnnormalizerProcessorStep(features=dict(config.output_features or {}), norm_map=config.normalization_mapping),
            DeviceProcessorStep(device="cpu"),
        ],
    )
