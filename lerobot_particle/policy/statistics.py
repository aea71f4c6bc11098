"""What the policy keeps from its training data, saved with the weights (``model.safetensors``):
the [-1, 1] normalisation bounds (thesis 4.3.1) and the per-action feature statistics μ_a, Σ_a
that selection and rotation correction need (eq. 4.8)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch
from lerobot.utils.constants import ACTION
from torch import Tensor, nn

from .. import geometry as g
from ..geometry import FeatureStats
from .errors import ParticlePolicyError


def as_numpy(x) -> np.ndarray:
    """A tensor or array-like as float64 numpy (on the CPU)."""
    if isinstance(x, Tensor):
        return x.detach().cpu().to(torch.float64).numpy()
    return np.asarray(x, dtype=np.float64)


class ParticleStatistics(nn.Module):
    """Buffers: ``bounds_low`` / ``bounds_high`` (3,) metres, cup frame; ``feature_mean`` (L, 3),
    ``feature_cov`` (L, 3, 3) and ``feature_count`` (L,) per action label (count 0: none); the
    initial-distance fit of thesis 5.6 as ``feature_distance_mean`` (L,) metres,
    ``feature_distance_slope`` (L, 3) and ``feature_residual_cov`` (L, 3, 3) (all zero: none,
    e.g. a checkpoint trained before it was kept); where the demonstrations pour as
    ``pour_point_mean`` (L, 3) metres, ``pour_point_cov`` (L, 3, 3) and ``pour_point_count`` (L,)
    (0: none); the plane on the request (beyond the thesis, its 6.3) as ``feature_request_mean`` (L, 2),
    ``feature_request_slope`` (L, 3, 2) and ``feature_request_residual_cov`` (L, 3, 3) (all zero: none)."""

    def __init__(self, action_labels: tuple[str, ...]):
        super().__init__()
        self.action_labels = tuple(action_labels)
        L = len(self.action_labels)
        self.register_buffer("bounds_low", -torch.ones(3))
        self.register_buffer("bounds_high", torch.ones(3))
        self.register_buffer("feature_mean", torch.zeros(L, 3, dtype=torch.float64))
        self.register_buffer("feature_cov", torch.eye(3, dtype=torch.float64).repeat(L, 1, 1))
        self.register_buffer("feature_count", torch.zeros(L, dtype=torch.long))
        self.register_buffer("feature_distance_mean", torch.zeros(L, dtype=torch.float64))
        self.register_buffer("feature_distance_slope", torch.zeros(L, 3, dtype=torch.float64))
        self.register_buffer("feature_residual_cov", torch.zeros(L, 3, 3, dtype=torch.float64))
        self.register_buffer("pour_point_mean", torch.zeros(L, 3, dtype=torch.float64))
        self.register_buffer("pour_point_cov", torch.zeros(L, 3, 3, dtype=torch.float64))
        self.register_buffer("pour_point_count", torch.zeros(L, dtype=torch.long))
        # the features' plane on the request (fill level, share; FeatureStats.at_request): all zero without one.
        # A checkpoint written before them loads with them zero (LeRobot loads non-strictly)
        self.register_buffer("feature_request_mean", torch.zeros(L, 2, dtype=torch.float64))
        self.register_buffer("feature_request_slope", torch.zeros(L, 3, 2, dtype=torch.float64))
        self.register_buffer("feature_request_residual_cov", torch.zeros(L, 3, 3, dtype=torch.float64))

    # --- normalisation bounds ---------------------------------------------------------
    def set_bounds_from_dataset_stats(self, dataset_stats: dict, config) -> None:
        """[-1, 1] bounds covering the dataset *and* its augmentation (4.3.1): horizontally the
        radius about the cup reached by any vertical rotation, times the largest scale;
        vertically the range scaled about the cup; widened by ``config.normalization_margin``."""
        lows, highs = [], []
        for key in (ACTION, config.moving_key, config.target_key):
            st = dataset_stats.get(key)
            if st is None or "min" not in st or "max" not in st:
                continue
            # LeRobot keeps (T, N, 3), (N, 3) or (3,) statistics depending on the feature
            lows.append(as_numpy(st["min"]).reshape(-1, 3).min(axis=0))
            highs.append(as_numpy(st["max"]).reshape(-1, 3).max(axis=0))
        if not lows:
            raise ParticlePolicyError(f"dataset_stats: no min/max for {ACTION!r} or {config.moving_key!r}; "
                                      f"is this a prepared particle dataset?")
        lo, hi = np.min(lows, axis=0), np.max(highs, axis=0)
        s_max = max(config.trajectory_scale_range) if config.augment else 1.0
        s_min = min(config.trajectory_scale_range) if config.augment else 1.0
        radius = math.hypot(max(abs(lo[0]), abs(hi[0])), max(abs(lo[1]), abs(hi[1]))) * s_max
        z_lo, z_hi = min(lo[2] * s_max, lo[2] * s_min), max(hi[2] * s_max, hi[2] * s_min)
        low = np.array([-radius, -radius, z_lo])
        high = np.array([radius, radius, z_hi])
        span = np.maximum(high - low, 1e-3)
        low, high = low - config.normalization_margin * span, high + config.normalization_margin * span
        self.bounds_low.copy_(torch.as_tensor(low, dtype=self.bounds_low.dtype))
        self.bounds_high.copy_(torch.as_tensor(high, dtype=self.bounds_high.dtype))

    @property
    def bounds(self) -> g.NormalizationBounds:
        return g.NormalizationBounds(low=self.bounds_low.cpu().double().numpy(),
                                     high=self.bounds_high.cpu().double().numpy())

    def normalize(self, x: Tensor) -> Tensor:
        """Metres → [-1, 1] per axis (thesis 4.3.1)."""
        lo, hi = self.bounds_low.to(x), self.bounds_high.to(x)
        return 2.0 * (x - lo) / (hi - lo) - 1.0

    def denormalize(self, x: Tensor) -> Tensor:
        """[-1, 1] → metres per axis."""
        lo, hi = self.bounds_low.to(x), self.bounds_high.to(x)
        return (x + 1.0) * 0.5 * (hi - lo) + lo

    # --- feature statistics -----------------------------------------------------------
    def set_feature_stats_from_dataset(self, dataset_meta, n_particles: int, horizon: int,
                                       cup_centre: str | None = None) -> str:
        """Read μ_a, Σ_a (eq. 4.8) from ``<dataset root>/meta/particle.json``, after checking that the
        dataset's N, T and (where ``cup_centre`` is given) cup-frame origin are the policy's; returns
        the dataset's cup-frame origin."""
        from ..data import ParticleDataError, load_particle_meta

        root = getattr(dataset_meta, "root", dataset_meta)
        try:
            meta = load_particle_meta(Path(root))
        except ParticleDataError as exc:
            raise ParticlePolicyError(f"dataset {root}: {exc}") from None
        if n_particles != meta.N or horizon != meta.T:
            raise ParticlePolicyError(
                f"dataset {root}: N={meta.N}, T={meta.T} but the policy has n_particles={n_particles}, "
                f"horizon={horizon}; prepare the data again with `lerobot-particle prepare --points {n_particles} "
                f"--timesteps {horizon}`, or train a new policy on it (a new one takes N and T from the dataset)")
        prepared_centre = meta.source.get("cup_centre", "mean")  # datasets prepared before the option: the mean
        if cup_centre is not None and prepared_centre != cup_centre:
            raise ParticlePolicyError(
                f"dataset {root} was prepared in the cup frame of cup_centre={prepared_centre!r} but the policy reads "
                f"its observations with cup_centre={cup_centre!r}; pass --policy.cup_centre={prepared_centre}")
        self.set_feature_stats(meta.feature_stats)
        return prepared_centre

    def set_feature_stats(self, stats: dict[str, FeatureStats]) -> None:
        for i, label in enumerate(self.action_labels):
            s = stats.get(label)
            if s is None:
                continue
            self.feature_mean[i] = torch.as_tensor(s.mean, dtype=torch.float64)
            self.feature_cov[i] = torch.as_tensor(s.cov, dtype=torch.float64)
            self.feature_count[i] = int(s.count)
            if s.distance_conditioned:
                self.feature_distance_mean[i] = float(s.distance_mean_m)
                self.feature_distance_slope[i] = torch.as_tensor(s.distance_slope, dtype=torch.float64)
                self.feature_residual_cov[i] = torch.as_tensor(s.residual_cov, dtype=torch.float64)
            if s.pour_point_mean is not None:
                self.pour_point_mean[i] = torch.as_tensor(s.pour_point_mean, dtype=torch.float64)
                self.pour_point_cov[i] = torch.as_tensor(s.pour_point_cov, dtype=torch.float64)
                self.pour_point_count[i] = int(s.count)
            else:  # statistics without a pour point replace one kept before
                self.pour_point_mean[i] = 0.0
                self.pour_point_cov[i] = 0.0
                self.pour_point_count[i] = 0
            fit = (s.request_mean, s.request_slope, s.request_residual_cov) if s.request_conditioned else (0.0, 0.0, 0.0)
            for buffer, value in zip((self.feature_request_mean, self.feature_request_slope, self.feature_request_residual_cov), fit):
                buffer[i] = torch.as_tensor(value, dtype=torch.float64)

    def feature_stats(self, label: str) -> FeatureStats:
        """μ_a, Σ_a of an action label (exact, as in ``action_labels``)."""
        i = self.action_labels.index(label)
        if int(self.feature_count[i]) == 0:
            raise ParticlePolicyError(
                f"no feature statistics for action {label!r} in this policy (trained without it, or built without "
                f"dataset_meta); selection and rotation correction need them")
        residual = self.feature_residual_cov[i].cpu().numpy()
        extra = {}
        if np.any(residual != 0):
            extra = dict(distance_mean_m=float(self.feature_distance_mean[i]),
                         distance_slope=self.feature_distance_slope[i].cpu().numpy(), residual_cov=residual)
        if int(self.pour_point_count[i]) > 0:
            extra.update(pour_point_mean=self.pour_point_mean[i].cpu().numpy(),
                         pour_point_cov=self.pour_point_cov[i].cpu().numpy())
        request_residual = self.feature_request_residual_cov[i].cpu().numpy()
        if np.any(request_residual != 0):
            extra.update(request_mean=self.feature_request_mean[i].cpu().numpy(),
                         request_slope=self.feature_request_slope[i].cpu().numpy(), request_residual_cov=request_residual)
        return FeatureStats(mean=self.feature_mean[i].cpu().numpy(), cov=self.feature_cov[i].cpu().numpy(),
                            count=int(self.feature_count[i]), **extra)
