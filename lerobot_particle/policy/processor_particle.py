"""Pre- and post-processors of the particle policy (LeRobot processor pipelines)."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import (
    AddBatchDimensionProcessorStep,
    DeviceProcessorStep,
    PolicyAction,
    PolicyProcessorPipeline,
    RenameObservationsProcessorStep,
)
from lerobot.processor.factory import make_policy_processor_pipelines

from .configuration_particle import ParticleDiffusionConfig


def make_particle_pre_post_processors(
    config: ParticleDiffusionConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """Constructs the pre-processor and post-processor pipelines of the particle policy.

    The pre-processing pipeline:
    1. Renames features (identity unless a rename map is given at load time).
    2. Adds a batch dimension to unbatched inputs.
    3. Moves the data to ``config.device``.

    The post-processing pipeline moves the action to the CPU.

    Normalisation to [-1, 1] (thesis 4.3.1) and the cup frame are *not* processor steps:
    the policy applies them itself with the bounds saved in its ``model.safetensors``
    (``statistics.bounds_low`` / ``bounds_high`` buffers), because (a) the training-time augmentation
    (rotation about the vertical through the cup, isotropic scaling) must act on metres in
    the cup frame before normalisation, (b) planning needs the cup centre to return world
    poses, and (c) in ``lerobot-eval`` the policy's output feature becomes the env's (7,)
    pose action, which a dataset-stats unnormaliser for the (N, 3) particle action would
    corrupt. ``dataset_stats`` is accepted for LeRobot's factory signature and unused here.
    """
    del dataset_stats  # the policy holds its own bounds
    return make_policy_processor_pipelines(
        input_steps=[
            RenameObservationsProcessorStep(rename_map={}),
            AddBatchDimensionProcessorStep(),
            DeviceProcessorStep(device=config.device),
        ],
        output_steps=[DeviceProcessorStep(device="cpu")],
    )
