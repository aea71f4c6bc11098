"""The non-learned reference: the nearest training demonstrations in place of the diffusion model.

``generator="nearest_demonstration"`` answers :meth:`ParticleDiffusionPolicy.generate_tracks`
without the model: for each scene, the training demonstrations of its action whose first clouds
(the moving object's and the target's, cup frame, grid order) are nearest to the observed ones,
nearest first, each one's rigid motion (Kabsch rotation and reference-point displacement from
its frame 0, :mod:`.rigid_motion`) applied to the observed moving cloud. Everything after the
candidates (Mahalanobis selection, the corrections, the arm's feasibility search) is the
policy's own, so the reference measures what the learned model adds over replaying the
demonstrations through the same planner.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from .errors import ParticlePolicyError
from .prepared_episodes import load_prepared_episodes

GENERATORS = ("diffusion", "nearest_demonstration")


def check_generator_fields(config) -> None:
    """``generator`` and ``reference_dataset`` of a config (:class:`ParticlePolicyError`)."""
    if config.generator not in GENERATORS:
        raise ParticlePolicyError(f"generator={config.generator!r}: expected one of {GENERATORS} ('diffusion': the "
                                  f"trained model; 'nearest_demonstration': the non-learned reference)")
    if config.generator == "nearest_demonstration" and not config.reference_dataset:
        raise ParticlePolicyError("generator='nearest_demonstration' replays the training demonstrations: pass "
                                  "reference_dataset=PATH, the prepared dataset the checkpoint was trained on")


def nearest_order(first_moving: np.ndarray, first_targets: np.ndarray, moving: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Demonstrations (P first moving clouds and targets, (P, N, 3) each) by their distance to the
    observed first clouds (N, 3), nearest first: the mean point distance (grid order) of the moving
    clouds plus that of the targets."""
    dist = (np.linalg.norm(first_moving - moving, axis=-1).mean(axis=-1)
            + np.linalg.norm(first_targets - target, axis=-1).mean(axis=-1))
    return np.argsort(dist, kind="stable")


def replay(demos: torch.Tensor, start: torch.Tensor, reference: str = "centroid") -> torch.Tensor:
    """Demonstrations' tracks (M, T, N, 3) replayed from the cloud ``start`` (N, 3): each one's rigid
    motion from its frame 0 (Kabsch rotation, ``reference`` point's displacement) applied to ``start``;
    (M, T, N, 3), frame 0 is ``start`` exactly."""
    from .rigid_motion import motion_from_track, track_from_motion

    unit = torch.ones(3, dtype=demos.dtype)
    motion = motion_from_track(demos, unit, reference)
    return track_from_motion(motion, unit, start.to(demos).expand(len(demos), *start.shape), reference)


@dataclass
class DemonstrationBank:
    """The training demonstrations of a prepared dataset: tracks (E, T, N, 3) and target clouds
    (E, N, 3), metres, cup frame, and their action labels."""

    tracks: np.ndarray
    targets: np.ndarray
    labels: list[str]
    root: str

    @classmethod
    def from_prepared(cls, root, n_particles: int, horizon: int, cup_centre: str | None) -> DemonstrationBank:
        """The ``train`` split of the prepared dataset at ``root``; its N, T and cup frame must be the policy's."""
        root = Path(root).expanduser()
        if not (root / "meta" / "particle.json").is_file():
            raise ParticlePolicyError(f"reference_dataset={str(root)!r}: no meta/particle.json there; pass the prepared "
                                      f"dataset the checkpoint was trained on (the main job's <runs>/prepared)")
        episodes = load_prepared_episodes(root)
        meta = episodes.meta
        prepared_centre = meta.source.get("cup_centre", "mean")
        if (n_particles, horizon) != (meta.N, meta.T) or prepared_centre != (cup_centre or "mean"):
            raise ParticlePolicyError(f"reference_dataset={str(root)!r}: N={meta.N}, T={meta.T}, cup_centre="
                                      f"{prepared_centre!r}, but the policy reads N={n_particles}, T={horizon}, "
                                      f"cup_centre={cup_centre or 'mean'!r}; pass the dataset it was trained on")
        train = episodes.split("train")
        return cls(episodes.tracks[train], episodes.targets[train], [episodes.tasks[i] for i in train], str(root))

    def nearest(self, moving: np.ndarray, target: np.ndarray, label: str, k: int) -> np.ndarray:
        """Indices of the ``k`` demonstrations of ``label`` nearest to the first clouds (N, 3) (:func:`nearest_order`)."""
        pool = np.flatnonzero(np.asarray(self.labels) == label)
        if pool.size == 0:
            raise ParticlePolicyError(f"reference_dataset {self.root}: no training demonstration of {label!r} "
                                      f"(it has {sorted(set(self.labels))})")
        return pool[nearest_order(self.tracks[pool, 0], self.targets[pool], moving, target)[:k]]

    def candidates(self, moving: torch.Tensor, target: torch.Tensor, labels: list[str], num_candidates: int,
                   reference: str = "centroid") -> torch.Tensor:
        """Tracks (B, M, T, N, 3), metres, cup frame, for observed clouds (B, N, 3): the M nearest
        demonstrations of each scene's label moved onto its moving cloud (frame 0 is the observed
        cloud exactly). M is ``num_candidates``, or fewer where the dataset holds fewer of a label."""
        m_np, t_np = moving.detach().cpu().double().numpy(), target.detach().cpu().double().numpy()
        picks = [self.nearest(m_np[b], t_np[b], labels[b], num_candidates) for b in range(len(m_np))]
        M = min(len(p) for p in picks)
        out = [replay(torch.as_tensor(self.tracks[pick[:M]]), torch.as_tensor(m_np[b]), reference)
               for b, pick in enumerate(picks)]
        return torch.stack(out).to(moving)


_BANKS: dict[tuple, DemonstrationBank] = {}


def demonstration_bank(config) -> DemonstrationBank:
    """The :class:`DemonstrationBank` of ``config.reference_dataset``, read once per process."""
    key = (str(Path(config.reference_dataset).expanduser().resolve()), config.n_particles, config.horizon,
           config.cup_centre)
    if key not in _BANKS:
        _BANKS[key] = DemonstrationBank.from_prepared(*key)
    return _BANKS[key]
