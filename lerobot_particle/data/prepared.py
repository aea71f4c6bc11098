"""The *prepared* particle dataset: what the policy trains on (thesis 4.3.1).

One LeRobot episode of one frame per sample (one phase of one demonstration). In the cup
frame (origin at the cup cloud's mean at t = 0, world axes, z up, metres), grid-ordered at
t = 0 and carried through the track, the frame holds:

- ``observation.particles.<moving>`` float32 (N, 3): the moving object's cloud at t = 0,
  the condition P_moving of eq. 4.2;
- ``observation.particles.<target>`` float32 (N, 3): the static target's cloud at t = 0;
- ``action`` float32 (T·N·3,): the moving object's whole track, the trajectory X of
  eq. 4.3, flat in (timestep, particle, xyz) order (:func:`track_from_action`; format 3).
  One row per sample makes a training batch ~10x cheaper to load than T frames read through
  delta timestamps, and a flat list converts to a tensor faster than a nested one: LeRobot's
  loader turns every stored array into Python lists and back (``benchmarks/bench_train_step.py``).
  The policy's ``forward`` gives it back its (T, N, 3) shape;
- optional ``observation.pour_request`` float32 (3,): what the demonstrator was asked (the fill
  level, the share poured, the grains; beyond the thesis, its 6.3): a policy trained on it is
  conditioned on the fill level and the share;
- ``task``: the action label (``pick``, ``pour`` or ``place``).

``meta/particle.json`` beside LeRobot's own metadata holds what the policy and the
planner need: N, T, object names, per-action feature statistics (μ_a, Σ_a of eq. 4.8 over
the training split), the training/validation split, and where the data came from.

The split is on disk (format 2): the LeRobotDataset at the root holds the training samples
only, so ``lerobot-train --dataset.root=<root>`` trains on them without ``--dataset.episodes``;
the validation samples are a second LeRobotDataset in ``<root>/validation``. Sample indices
(``splits``) number the training samples first (= the root's episode indices), then the
validation samples. The root's ``meta/stats.json`` keeps the min / max / mean / std of
``action`` and the clouds over *all* samples, the range the policy's bounds are fitted to, so
that the training numerics do not depend on where the validation samples are stored.
Format-2 datasets (the track stored as (T, N, 3)) and format-1 datasets (every sample at the
root as well) still load.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import geometry as g
from ..geometry import FeatureStats
from ..provenance import provenance
from .atomic_write import begin_write, discard_partial, finish_write
from .errors import ParticleDataError

#: The action labels a of eq. 4.2, in one-hot order (also the phase labels of a demonstration).
ACTIONS = ("pick", "pour", "place")
#: what a demonstration was asked, and what the policy is asked (gym_pour's ``pour_request``): fill level, share, grains
REQUEST_KEY = "observation.pour_request"
PARTICLE_META_FILE = "meta/particle.json"
#: 3: the track stored flat (T·N·3,); 2: stored (T, N, 3); 1: the validation samples at the root too
FORMAT_VERSION = 3
#: Where the validation samples live, relative to the root (a LeRobotDataset of their own).
VALIDATION_DIR = "validation"


def particle_key(obj: str) -> str:
    """The LeRobot feature key of an object's cloud: ``observation.particles.<obj>``."""
    return f"observation.particles.{obj}"


def prepared_features(N: int, T: int, moving: str = "bottle", target: str = "cup", *,
                      format_version: int = FORMAT_VERSION, with_request: bool = False) -> dict:
    """LeRobot ``features`` of a prepared dataset with ``N`` particles and ``T`` timesteps
    (``format_version`` 3: the track flat; 2: (T, N, 3)); ``with_request``: and the request."""
    cloud = {"dtype": "float32", "shape": (N, 3), "names": ["particle", "xyz"]}
    if format_version >= 3:
        track = {"dtype": "float32", "shape": (T * N * 3,), "names": None}
    else:
        track = {"dtype": "float32", "shape": (T, N, 3), "names": ["timestep", "particle", "xyz"]}
    request = {REQUEST_KEY: {"dtype": "float32", "shape": (3,), "names": ["fill", "share", "grains"]}} if with_request else {}
    return {particle_key(moving): dict(cloud), particle_key(target): dict(cloud), **request, "action": track}


def track_from_action(action, T: int, N: int):
    """A stored ``action`` (..., T·N·3) (format 3) or (..., T, N, 3) (format 2) as tracks
    (..., T, N, 3); numpy arrays and torch tensors alike (a view where the memory allows)."""
    shape = tuple(action.shape)
    if shape[-3:] == (T, N, 3):
        return action
    if not shape or shape[-1] != T * N * 3:
        raise ParticleDataError(f"action: expected a track of T={T} x N={N} x 3 values, flat ({T * N * 3},) or "
                                f"({T}, {N}, 3), got shape {shape}; is this a prepared dataset of another N or T?")
    return action.reshape(*shape[:-1], T, N, 3)


@dataclass(frozen=True)
class PreparedSample:
    """One training sample: the moving object's track (T, N, 3), the target cloud (N, 3),
    the action label; cup-frame metres, grid-ordered; optionally the demonstration's request (3,)."""

    track: np.ndarray
    target: np.ndarray
    action: str
    source_episode: int = -1
    request: np.ndarray | None = None

    def __post_init__(self):
        tr = np.asarray(self.track)
        tg = np.asarray(self.target)
        if tr.ndim != 3 or tr.shape[-1] != 3 or tg.shape != tr.shape[1:]:
            raise ParticleDataError(
                f"PreparedSample: track must be (T, N, 3) and target (N, 3) with the same N; got {tr.shape} and {tg.shape}"
            )
        if not (np.all(np.isfinite(tr)) and np.all(np.isfinite(tg))):
            raise ParticleDataError("PreparedSample: non-finite values in track or target")
        if self.action not in ACTIONS:
            raise ParticleDataError(f"PreparedSample: unknown action {self.action!r}; expected one of {ACTIONS}")


@dataclass
class ParticleMeta:
    """Contents of ``meta/particle.json``."""

    N: int
    T: int
    moving: str = "bottle"
    target: str = "cup"
    feature_stats: dict[str, FeatureStats] = field(default_factory=dict)
    splits: dict[str, list[int]] = field(default_factory=dict)
    source: dict = field(default_factory=dict)
    format_version: int = FORMAT_VERSION

    def to_json(self) -> dict:
        return {
            "format_version": self.format_version,
            "N": self.N,
            "T": self.T,
            "moving": self.moving,
            "target": self.target,
            "feature_names": ["d_inter_m", "theta_rot_rad", "theta_rel_rad"],
            "feature_stats": {a: s.to_dict() for a, s in self.feature_stats.items()},
            "splits": self.splits,
            "source": self.source,
        }

    @classmethod
    def from_json(cls, d: dict, where: str = "meta/particle.json") -> ParticleMeta:
        try:
            return cls(
                N=int(d["N"]),
                T=int(d["T"]),
                moving=str(d["moving"]),
                target=str(d["target"]),
                feature_stats={a: FeatureStats.from_dict(s) for a, s in d["feature_stats"].items()},
                splits={k: [int(i) for i in v] for k, v in d.get("splits", {}).items()},
                source=dict(d.get("source", {})),
                format_version=int(d.get("format_version", FORMAT_VERSION)),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ParticleDataError(f"{where}: malformed particle metadata ({exc!r}); re-run `lerobot-particle prepare`") from None


def load_particle_meta(root) -> ParticleMeta:
    """Read ``meta/particle.json`` of a prepared dataset at ``root``."""
    path = Path(root) / PARTICLE_META_FILE
    if not path.is_file():
        raise ParticleDataError(
            f"{path}: not found; {root} is not a prepared particle dataset (make one with `lerobot-particle prepare`)"
        )
    try:
        return ParticleMeta.from_json(json.loads(path.read_text()), str(path))
    except json.JSONDecodeError as exc:
        raise ParticleDataError(f"{path}: invalid JSON ({exc}); write the dataset again with `lerobot-particle "
                                "prepare --raw RAW --output ... --overwrite`") from None


def _write_episodes(samples: list[PreparedSample], root: Path, repo_id: str, N: int, T: int, moving: str, target: str,
                    fps: int, format_version: int, with_request: bool = False):
    """One LeRobotDataset at ``root`` (must not exist) with one single-frame episode per sample."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features = prepared_features(N, T, moving, target, format_version=format_version, with_request=with_request)
    ds = LeRobotDataset.create(repo_id, fps=fps, features=features, root=root, use_videos=False)
    try:
        key_m, key_t = particle_key(moving), particle_key(target)
        for s in samples:
            track = s.track.astype(np.float32)
            frame = {key_m: track[0], key_t: s.target.astype(np.float32), "action": track.reshape(features["action"]["shape"]),
                     "task": s.action}
            if with_request:
                frame[REQUEST_KEY] = np.asarray(s.request, dtype=np.float32)
            ds.add_frame(frame)
            ds.save_episode()
    except BaseException:
        discard_partial(ds, root)  # closes the parquet writer; the caller removes the rest
        raise
    ds.finalize()
    return ds


def _split_order(n: int, splits: dict[str, list[int]] | None) -> tuple[list[int], list[int]]:
    """(train, validation) sample indices; every sample in exactly one of them."""
    if splits is None:
        return list(range(n)), []
    unknown = sorted(set(splits) - {"train", "validation"})
    train, val = [int(i) for i in splits.get("train", [])], [int(i) for i in splits.get("validation", [])]
    if unknown or sorted(train + val) != list(range(n)) or not train:
        raise ParticleDataError(f"splits: expected 'train' (non-empty) and 'validation' holding each of the {n} sample "
                                f"indices once, got keys {sorted(splits)} with {len(train)} + {len(val)} indices")
    return train, val


def write_prepared_dataset(
    samples: Iterable[PreparedSample],
    root,
    repo_id: str,
    *,
    feature_stats: dict[str, FeatureStats],
    splits: dict[str, list[int]] | None = None,
    source: dict | None = None,
    moving: str = "bottle",
    target: str = "cup",
    fps: int = 10,
    overwrite: bool = False,
    format_version: int = FORMAT_VERSION,
):
    """Write samples as a LeRobotDataset at ``root`` (the training split) plus
    ``<root>/validation`` (the validation split) and ``meta/particle.json`` (see module doc).

    ``splits`` holds indices into ``samples``; the samples are renumbered training first,
    keeping their order within each split. The dataset is built in ``<root>.partial`` and
    moved into place only when complete, so an interrupted run never leaves a dataset that
    loads as if whole. ``format_version`` 2 stores the tracks as (T, N, 3), as versions before
    format 3 did. Returns the training :class:`~lerobot.datasets.lerobot_dataset.LeRobotDataset`.
    """
    from lerobot.datasets.compute_stats import aggregate_feature_stats
    from lerobot.datasets.io_utils import load_stats, write_stats
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    if format_version not in (2, FORMAT_VERSION):
        raise ParticleDataError(f"format_version {format_version}: write 2 (tracks (T, N, 3)) or {FORMAT_VERSION} (flat)")
    root, partial = begin_write(root, overwrite)
    samples = list(samples)
    if not samples:
        raise ParticleDataError("write_prepared_dataset: no samples to write")
    T, N = samples[0].track.shape[:2]
    with_request = samples[0].request is not None
    for i, s in enumerate(samples):
        if s.track.shape != (T, N, 3):
            raise ParticleDataError(f"sample {i}: track shape {s.track.shape}, expected {(T, N, 3)} like sample 0")
        if (s.request is not None) != with_request:
            raise ParticleDataError(f"sample {i}: {'no request' if with_request else 'a request'}, unlike sample 0; every "
                                    f"sample carries its demonstration's request, or none does")
    train, val = _split_order(len(samples), splits)
    order = train + val
    try:
        _write_episodes([samples[i] for i in train], partial, repo_id, N, T, moving, target, fps, format_version, with_request)
        if val:
            _write_episodes([samples[i] for i in val], partial / VALIDATION_DIR, f"{repo_id}_{VALIDATION_DIR}", N, T,
                            moving, target, fps, format_version, with_request)
            stats, val_stats = load_stats(partial), load_stats(partial / VALIDATION_DIR)
            for key in (particle_key(moving), particle_key(target), "action"):
                stats[key] = aggregate_feature_stats([stats[key], val_stats[key]])
            write_stats(stats, partial)
        meta = ParticleMeta(N=N, T=T, moving=moving, target=target, feature_stats=feature_stats,
                            splits={"train": list(range(len(train))), "validation": list(range(len(train), len(order)))},
                            source=source or {}, format_version=format_version)
        meta_json = meta.to_json()
        meta_json["split_datasets"] = {"train": ".", "validation": VALIDATION_DIR if val else None}
        meta_json["source_episodes"] = [int(samples[i].source_episode) for i in order]
        meta_json["written_by"] = {k: v for k, v in provenance().items() if k in ("commit", "utc")}
        (partial / PARTICLE_META_FILE).write_text(json.dumps(meta_json, indent=2))
    except BaseException:
        discard_partial(None, partial)
        raise
    finish_write(partial, root)
    return LeRobotDataset(repo_id, root=root)


def split_roots(root) -> list[Path]:
    """The LeRobotDatasets of a prepared dataset, in sample order: ``[root, root/validation]``
    (format 2; the root alone when there is no validation split) or ``[root]`` (format 1,
    every sample at the root)."""
    root = Path(root)
    meta = load_particle_meta(root)
    if meta.format_version < 2 or not meta.splits.get("validation"):
        return [root]
    val = root / VALIDATION_DIR
    if not (val / "meta" / "info.json").is_file():
        raise ParticleDataError(f"{root}: meta/particle.json lists {len(meta.splits['validation'])} validation samples "
                                f"but {val} is not a LeRobotDataset; re-run `lerobot-particle prepare`")
    return [root, val]


def feature_stats_table(stats: dict[str, FeatureStats]) -> str:
    """Table 4.1 analogue: mean and standard deviation of each feature per action."""
    rows = ["action   d_inter (m)        θ_rot (deg)          θ_rel (deg)          samples"]
    for action in [a for a in ACTIONS if a in stats] + [a for a in stats if a not in ACTIONS]:
        s = stats[action]
        sd = np.sqrt(np.maximum(np.diag(s.cov), 0.0))
        rows.append(
            f"{action:8s} {s.mean[0]:.3f} ± {sd[0]:.3f}    "
            f"{math.degrees(s.mean[1]):7.2f} ± {math.degrees(sd[1]):6.2f}    "
            f"{math.degrees(s.mean[2]):7.2f} ± {math.degrees(sd[2]):6.2f}    {s.count}"
        )
    pours = [(a, stats[a]) for a in ACTIONS if a in stats]
    if any(s.pour_point_mean is not None for _, s in pours):
        rows.append("where the opening is at the deepest tilt (cm; along the pour, lateral, above the rim):")
        for action, s in pours:
            if s.pour_point_mean is None:
                rows.append(f"{action:8s} none kept: not every demonstration of it starts upright")
                continue
            sd = 100 * np.sqrt(np.maximum(np.diag(s.pour_point_cov), 0.0))
            m = 100 * s.pour_point_mean
            rows.append(f"{action:8s} {m[0]:6.2f} ± {sd[0]:.2f}   {m[1]:6.2f} ± {sd[1]:.2f}   {m[2]:6.2f} ± {sd[2]:.2f}")
    return "\n".join(rows)


def pour_points_of(samples) -> dict[str, np.ndarray]:
    """{action: (K, 3)} the pour point (:func:`~lerobot_particle.geometry.pour_point_offset`,
    metres) of every sample of each action whose every sample starts upright (pour, pick); an
    action with one that does not (place starts tilted) has none."""
    points: dict[str, list | None] = {}
    for s in samples:
        if s.action in points and points[s.action] is None:
            continue
        try:
            points.setdefault(s.action, []).append(g.pour_point_offset(s.track, s.target)[0])
        except g.GeometryError:
            points[s.action] = None
    return {a: np.stack(p) for a, p in points.items() if p}
