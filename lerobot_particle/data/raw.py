"""The *raw* particle-track dataset: tracked object particles from a demonstration video.

One LeRobot episode per demonstration. Per frame:

- ``observation.particles.<object>`` float32 (N_raw, 3): the object's tracked particles in
  the frame named by the metadata (``world``: z up, metres);
- ``observation.particles.<object>.valid`` bool (N_raw,): False where the tracker lost the
  particle or depth was invalid (the coordinates are then NaN);
- optional ``observation.images.<camera>`` (H, W, 3) uint8 and ``observation.depth.<camera>``
  float32 (H, W) metres;
- optional ``observation.pour_request`` float32 (3,): what the demonstrator was asked (beyond the
  thesis, its 6.3): the bottle's fill level (share of its capacity), the share of its content
  poured, the grains in the bottle; the same every frame of an episode;
- ``task``: the phase label of the frame (``pick``, ``pour``, ``place``).

``meta/particle_raw.json`` holds the object names, the coordinate frame, the camera
(intrinsics, distortion, extrinsics = hand-eye calibration), the source (simulation
with its noise model, or a named tracker), and ``invalid``: per phase and object, the
invalid readings and the tracks without any / with some invalid reading, summed over the
demonstrations (:func:`lerobot_particle.data.quality.reading_counts`).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from ..errors import check_repo_id
from .atomic_write import begin_write, discard_partial, finish_write
from .camera import CameraModel
from .dataset_files import open_lerobot_dataset
from .errors import ParticleDataError
from .prepared import ACTIONS, REQUEST_KEY, particle_key
from .quality import add_counts, reading_counts
from .raw_meta import RAW_META_FILE, RawMeta, load_raw_meta


def valid_key(obj: str) -> str:
    return f"{particle_key(obj)}.valid"


def raw_features(objects: dict[str, int], *, camera_name: str = "front", image_hw: tuple[int, int] | None = None,
                 with_depth: bool = False, with_request: bool = False) -> dict:
    """LeRobot ``features`` of a raw dataset: ``objects`` maps object name -> particle count."""
    if not objects:
        raise ParticleDataError("raw_features: give at least one object, e.g. {'bottle': 200, 'cup': 200}")
    feats: dict = {}
    for name, n in objects.items():
        if int(n) < 3:
            raise ParticleDataError(f"raw_features: object {name!r} has {n} particles; at least 3 are needed")
        feats[particle_key(name)] = {"dtype": "float32", "shape": (int(n), 3), "names": ["particle", "xyz"]}
        feats[valid_key(name)] = {"dtype": "bool", "shape": (int(n),), "names": ["particle"]}
    if image_hw is not None:
        h, w = image_hw
        feats[f"observation.images.{camera_name}"] = {"dtype": "image", "shape": (h, w, 3), "names": ["height", "width", "channels"]}
        if with_depth:
            feats[f"observation.depth.{camera_name}"] = {"dtype": "float32", "shape": (h, w), "names": ["height", "width"]}
    if with_request:
        feats[REQUEST_KEY] = {"dtype": "float32", "shape": (3,), "names": ["fill", "share", "grains"]}
    return feats


@dataclass
class RawEpisode:
    """One demonstration: per object a track (T, N, 3) and validity (T, N); a phase per frame;
    optionally what the demonstrator was asked, ``request`` (3,): fill level, share, grains."""

    tracks: dict[str, np.ndarray]
    valid: dict[str, np.ndarray]
    phases: list[str]
    rgb: np.ndarray | None = None
    depth: np.ndarray | None = None
    info: dict = field(default_factory=dict)
    request: np.ndarray | None = None

    @property
    def num_frames(self) -> int:
        return len(self.phases)

    def check(self, where: str = "episode") -> None:
        """Raise :class:`ParticleDataError` naming the first inconsistency."""
        T = len(self.phases)
        if T < 2:
            raise ParticleDataError(f"{where}: needs at least 2 frames, got {T}")
        bad = sorted({p for p in self.phases if p not in ACTIONS})
        if bad:
            raise ParticleDataError(f"{where}: unknown phase labels {bad}; expected {ACTIONS}")
        if set(self.tracks) != set(self.valid):
            raise ParticleDataError(f"{where}: tracks for {sorted(self.tracks)} but validity for {sorted(self.valid)}")
        for name, trk in self.tracks.items():
            trk = np.asarray(trk)
            if trk.ndim != 3 or trk.shape[0] != T or trk.shape[2] != 3:
                raise ParticleDataError(f"{where}: object {name!r} track has shape {trk.shape}, expected ({T}, N, 3)")
            v = np.asarray(self.valid[name])
            if v.shape != trk.shape[:2]:
                raise ParticleDataError(f"{where}: object {name!r} validity has shape {v.shape}, expected {trk.shape[:2]}")
            if np.any(~np.isfinite(trk[v.astype(bool)])):
                raise ParticleDataError(f"{where}: object {name!r} has non-finite coordinates marked valid")
        for key, arr, nd in (("rgb", self.rgb, 4), ("depth", self.depth, 3)):
            if arr is not None and (np.ndim(arr) != nd or len(arr) != T):
                raise ParticleDataError(f"{where}: {key} has shape {np.shape(arr)}, expected {T} frames")
        if self.request is not None:
            check_request(self.request, where)


def check_request(request, where: str) -> np.ndarray:
    """A demonstration's request (3,): fill level in (0, 1], share in (0, 1], grains >= 1 (a typed error otherwise)."""
    r = np.asarray(request, dtype=np.float64).reshape(-1)
    if r.shape != (3,) or not np.all(np.isfinite(r)) or not (0 < r[0] <= 1 and 0 < r[1] <= 1 and r[2] >= 1):
        raise ParticleDataError(f"{where}: request {np.asarray(request).tolist()}: expected (fill level in (0, 1], share "
                                f"poured in (0, 1], grains in the bottle >= 1)")
    return r


def write_raw_dataset(
    episodes: Iterable[RawEpisode],
    root,
    repo_id: str,
    *,
    objects: dict[str, int],
    camera: CameraModel | None,
    source: dict,
    fps: int,
    frame: str = "world",
    camera_name: str = "front",
    image_hw: tuple[int, int] | None = None,
    with_depth: bool = False,
    with_request: bool = False,
    overwrite: bool = False,
    on_episode: Callable[[int], None] | None = None,
):
    """Write demonstrations as a raw particle-track LeRobotDataset at ``root``. ``with_request``:
    every episode carries its request (``observation.pour_request``); without it none may.

    ``episodes`` may be a generator (e.g. a running collection). The dataset is built in
    ``<root>.partial`` and renamed only once every episode and the metadata are written: an
    interrupted or failed run leaves no dataset that loads as if whole.
    """
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    check_repo_id(repo_id)
    if int(fps) < 1:
        raise ParticleDataError(f"fps: expected a frame rate >= 1, got {fps}")
    root, partial = begin_write(root, overwrite)
    features = raw_features(objects, camera_name=camera_name, image_hw=image_hw, with_depth=with_depth, with_request=with_request)
    count = 0
    invalid: dict = {}
    ds = None
    try:
        ds = LeRobotDataset.create(repo_id, fps=fps, features=features, root=partial, use_videos=False)
        # LeRobot numbers a new episode's tasks in the order of a set (hash-randomised per process):
        # registering the phase labels first keeps task_index, and so the files, reproducible
        ds.meta.save_episode_tasks(list(ACTIONS))
        for i, ep in enumerate(episodes):
            ep.check(f"episode {i}")
            if set(ep.tracks) != set(objects):
                raise ParticleDataError(f"episode {i}: objects {sorted(ep.tracks)}, expected {sorted(objects)}")
            for name, n in objects.items():
                if ep.tracks[name].shape[1] != n:
                    raise ParticleDataError(f"episode {i}: object {name!r} has {ep.tracks[name].shape[1]} particles, expected {n}")
            if (ep.request is not None) != with_request:
                raise ParticleDataError(f"episode {i}: " + ("no request, but the dataset has observation.pour_request: give every "
                                        "episode its request" if with_request else "a request, but the dataset was "
                                        "written without one: pass with_request=True"))
            for t in range(ep.num_frames):
                frame_dict = {"task": ep.phases[t]}
                if with_request:
                    frame_dict[REQUEST_KEY] = np.asarray(ep.request, dtype=np.float32)
                for name in objects:
                    v = np.asarray(ep.valid[name][t], dtype=bool)
                    pts = np.where(v[:, None], ep.tracks[name][t], np.nan).astype(np.float32)
                    frame_dict[particle_key(name)] = pts
                    frame_dict[valid_key(name)] = v
                if image_hw is not None:
                    if ep.rgb is None:
                        raise ParticleDataError(f"episode {i}: the dataset has images but the episode has no rgb")
                    frame_dict[f"observation.images.{camera_name}"] = ep.rgb[t]
                    if with_depth:
                        frame_dict[f"observation.depth.{camera_name}"] = np.asarray(ep.depth[t], dtype=np.float32)
                ds.add_frame(frame_dict)
            ds.save_episode()
            add_counts(invalid, reading_counts(ep.valid, ep.phases))
            count += 1
            if on_episode is not None:
                on_episode(count)
        if count == 0:
            raise ParticleDataError("write_raw_dataset: no episodes were given")
        ds.finalize()
        meta = RawMeta(objects=list(objects), frame=frame, camera=camera, source=source, fps=fps, invalid=invalid)
        (partial / RAW_META_FILE).write_text(json.dumps(meta.to_json(), indent=2))
    except BaseException:
        discard_partial(ds, partial)
        raise
    finish_write(partial, root)
    return LeRobotDataset(repo_id, root=root)


def load_raw_episodes(root, repo_id: str = "local/raw") -> tuple[RawMeta, list[RawEpisode]]:
    """Read every episode of a raw dataset (particles, validity and phases; no images)."""
    meta = load_raw_meta(root)
    ds = open_lerobot_dataset(repo_id, root, kind="raw")
    missing = [k for o in meta.objects for k in (particle_key(o), valid_key(o)) if k not in ds.features]
    if missing:
        raise ParticleDataError(f"{root}: raw dataset lacks features {missing}; it was not written by write_raw_dataset")
    tasks = {int(row.task_index): str(name) for name, row in ds.meta.tasks.iterrows()}
    hf = ds.hf_dataset.with_format("numpy")
    cols = [particle_key(o) for o in meta.objects] + [valid_key(o) for o in meta.objects]
    ep_index = np.asarray(hf["episode_index"])
    task_index = np.asarray(hf["task_index"])
    if REQUEST_KEY in ds.features:
        cols.append(REQUEST_KEY)
    data = {c: np.stack(hf[c]) if not isinstance(hf[c], np.ndarray) else hf[c] for c in cols}
    episodes = []
    for e in np.unique(ep_index):
        rows = np.flatnonzero(ep_index == e)
        episodes.append(RawEpisode(
            tracks={o: data[particle_key(o)][rows].astype(np.float64) for o in meta.objects},
            valid={o: data[valid_key(o)][rows].astype(bool) for o in meta.objects},
            phases=[tasks[int(i)] for i in task_index[rows]],
            info={"episode_index": int(e)},
            request=data[REQUEST_KEY][rows[0]].astype(np.float64) if REQUEST_KEY in data else None,
        ))
    return meta, episodes
