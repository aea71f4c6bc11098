"""A prepared particle dataset in memory (its training and validation samples as numpy arrays)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..data import load_particle_meta
from .errors import ParticlePolicyError


@dataclass
class PreparedEpisodes:
    """A prepared dataset in memory: tracks (E, T, N, 3), target clouds (E, N, 3), labels, and what each
    demonstration was asked (E, 3) (fill level, share, grains; None: a dataset without requests)."""

    tracks: np.ndarray
    targets: np.ndarray
    tasks: list[str]
    meta: object  # ParticleMeta
    requests: np.ndarray | None = None

    def split(self, name: str) -> list[int]:
        idx = self.meta.splits.get(name)
        if idx is None:
            raise ParticlePolicyError(f"dataset has no {name!r} split (have {sorted(self.meta.splits)})")
        n = len(self.tracks)
        bad = [i for i in idx if isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < n]
        if bad:
            raise ParticlePolicyError(f"meta/particle.json: the {name!r} split names sample(s) {bad[:5]} that are not in "
                                      f"the dataset (it holds samples 0..{n - 1}); re-run `lerobot-particle prepare`")
        return list(idx)


def _read_samples(root, repo_id: str, meta) -> tuple[np.ndarray, np.ndarray, list[str], np.ndarray | None]:
    """Tracks (E, T, N, 3), target clouds (E, N, 3), labels and requests (E, 3) or None of one LeRobotDataset,
    by episode."""
    from ..data import ParticleDataError, particle_key, track_from_action
    from ..data.dataset_files import open_lerobot_dataset
    from ..data.prepared import REQUEST_KEY

    ds = open_lerobot_dataset(repo_id, root)
    hf = ds.hf_dataset.with_format("numpy")
    key_m, key_t = particle_key(meta.moving), particle_key(meta.target)
    for key in (key_m, key_t):
        if key not in hf.column_names:
            raise ParticlePolicyError(f"{root}: no {key!r} feature; not a prepared particle dataset")
    if len(hf) != ds.meta.total_episodes:
        raise ParticlePolicyError(f"{root}: {len(hf)} frames in {ds.meta.total_episodes} episodes; a prepared dataset "
                                  "has one frame per sample (re-run `lerobot-particle prepare`)")
    order = np.argsort(np.asarray(hf["episode_index"]))
    try:  # format 3 stores each track flat, format 2 as (T, N, 3)
        tracks = track_from_action(np.stack(list(hf["action"])), meta.T, meta.N).astype(np.float64)[order]
    except ParticleDataError as exc:
        raise ParticlePolicyError(f"{root}: {exc}") from None
    target = np.stack(list(hf[key_t])).astype(np.float64)[order]
    task_index = np.asarray(hf["task_index"])[order]
    names = {int(i): str(t) for t, i in zip(ds.meta.tasks.index, ds.meta.tasks["task_index"])}
    requests = np.stack(list(hf[REQUEST_KEY])).astype(np.float64)[order] if REQUEST_KEY in hf.column_names else None
    return tracks, target, [names[int(i)] for i in task_index], requests


def load_prepared_episodes(root, repo_id: str = "local/prepared") -> PreparedEpisodes:
    """Every sample of a prepared dataset at ``root`` as numpy arrays, indexed as its splits
    are: the training samples at the root, then those of ``<root>/validation``."""
    from ..data.prepared import split_roots

    meta = load_particle_meta(root)
    parts = [_read_samples(r, repo_id, meta) for r in split_roots(root)]
    tracks = np.concatenate([p[0] for p in parts])
    target = np.concatenate([p[1] for p in parts])
    n = sum(len(v) for v in meta.splits.values())
    if meta.format_version >= 2 and len(tracks) != n:
        raise ParticlePolicyError(f"{root}: {len(tracks)} samples on disk but meta/particle.json splits list {n}; "
                                  "re-run `lerobot-particle prepare`")
    requests = None if any(p[3] is None for p in parts) else np.concatenate([p[3] for p in parts])
    return PreparedEpisodes(tracks, target, [t for p in parts for t in p[2]], meta, requests)
