"""The optimiser the policy's training preset names (registered with LeRobot on import)."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.optim import AdamConfig, OptimizerConfig


@OptimizerConfig.register_subclass("adam_fused")
@dataclass
class FusedAdamConfig(AdamConfig):
    """LeRobot's ``adam`` with torch's fused kernel (``torch.optim.Adam(fused=True)``, CPU and CUDA)."""

    fused: bool = True
