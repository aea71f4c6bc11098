"""Raw particle-track dataset -> prepared training dataset (thesis 4.3.1).

Per demonstration: the readings a tracker lost completed from the object's measured rigid motion
(:func:`complete_episode`); per phase: clean (invalid depth, 3σ median outliers, 20 cm rule) ->
Savitzky-Golay (5, 2) -> resample to T frames and N particles -> grid order at t = 0 ->
cup-centred frame. The per-action feature statistics (μ_a, Σ_a of eq. 4.8) are fitted on
the training split only and stored in the prepared dataset's ``meta/particle.json``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import geometry as g
from ..errors import ParticleUsageError, check_output_path, check_repo_id
from .atomic_write import check_output
from .errors import ParticleDataError
from .prepared import ACTIONS, PreparedSample, feature_stats_table, pour_points_of, write_prepared_dataset
from .quality import add_counts, cleaning_counts
from .raw import RawEpisode, load_raw_episodes


def prepare_target_cloud(cup_track: np.ndarray, valid: np.ndarray | None, N: int, rng) -> np.ndarray:
    """The static target's cloud (N, 3): cleaned, per-particle temporal median, resampled to N,
    grid-ordered (world frame)."""
    cleaned = g.clean_tracks(cup_track, valid)
    return g.prepare_cloud(np.median(cleaned.tracks, axis=0), N, rng)


def prepare_moving_track(track: np.ndarray, valid: np.ndarray | None, N: int, T: int, rng) -> np.ndarray:
    """The moving object's phase track -> (T, N, 3), grid-ordered at t = 0 (world frame)."""
    cleaned = g.clean_tracks(track, valid)
    smooth = g.savgol_smooth(cleaned.tracks)
    sample = g.resample_points(g.resample_time(smooth, T), N, rng)
    return sample[:, g.order_cloud(sample[0])]


def prepare_track(raw, valid, cup_points, rng, *, N: int = 25, T: int = 100, cup_centre: str = "mean"):
    """Thesis 4.3.1 on one raw (T_raw, N_raw, 3) z-up track: the (T, N, 3) sample in the cup
    frame of ``cup_points`` (origin :func:`~lerobot_particle.geometry.cup_centre`), grid-ordered like
    every prepared sample, and the cleaning result (:class:`~lerobot_particle.geometry.CleanedTracks`,
    for reports)."""
    cleaned = g.clean_tracks(raw, valid)
    sample, _ = g.to_cup_frame(prepare_moving_track(raw, valid, N, T, rng), cup_points, cup_centre)
    return sample, cleaned


def phase_ranges(phases: list[str]) -> dict[str, tuple[int, int]]:
    """Frame ranges [start, end) of each phase; phases must be contiguous and in order."""
    ranges: dict[str, tuple[int, int]] = {}
    start = 0
    for t in range(1, len(phases) + 1):
        if t == len(phases) or phases[t] != phases[start]:
            label = phases[start]
            if label in ranges:
                raise ParticleDataError(f"phase {label!r} occurs twice (frames {ranges[label]} and {start}-{t}); phases must be contiguous")
            ranges[label] = (start, t)
            start = t
    return ranges


def complete_episode(episode: RawEpisode, objects) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{object: (tracks, valid)} of the whole demonstration completed from the object's measured rigid
    motion (:func:`~lerobot_particle.geometry.fill_rigid_gaps`): every particle seen in the first
    frame is carried through the frames it was not measured in, as SpatialTracker reports the
    particles it seeded there (the neck of a bottle, untextured, is seen while it stands and lost
    once it moves; its place on the bottle is known from then)."""
    return {obj: g.fill_rigid_gaps(episode.tracks[obj], episode.valid[obj], seen_first=True, min_measured_share=0.0)
            for obj in objects}


#: a phase whose object keeps fewer particles tracked throughout cannot be prepared (clean_tracks' minimum)
MIN_TRACKED_PARTICLES = 3


def prepare_episode(episode: RawEpisode, rng, *, N: int = 25, T: int = 100, moving: str = "bottle",
                    target: str = "cup", episode_index: int = -1, min_phase_frames: int = 5,
                    cup_centre: str = "mean", skipped: list | None = None,
                    completed: dict | None = None) -> list[PreparedSample]:
    """One raw demonstration -> one :class:`PreparedSample` per phase (cup frame, its origin
    :func:`~lerobot_particle.geometry.cup_centre` of the phase's target cloud).

    Each object's track is first completed from its measured rigid motion (:func:`complete_episode`;
    ``completed``: its result, when the caller already has it).
    A phase in which an object keeps fewer than :data:`MIN_TRACKED_PARTICLES` particles (the tracker
    lost it) raises, or, given a ``skipped`` list, is left out and recorded there."""
    where = f"episode {episode_index}"
    for obj in (moving, target):
        if obj not in episode.tracks:
            raise ParticleDataError(f"{where}: no particles for object {obj!r}; it has {sorted(episode.tracks)}")
    samples = []
    try:
        whole = completed if completed is not None else complete_episode(episode, (moving, target))
    except g.GeometryError as exc:
        raise ParticleDataError(f"{where}: {exc}") from None
    for action, (start, end) in phase_ranges(episode.phases).items():
        if end - start < min_phase_frames:
            raise ParticleDataError(f"{where}: phase {action!r} has {end - start} frames; at least {min_phase_frames} are needed")
        sl = slice(start, end)
        try:
            completed = {obj: (tracks[sl], valid[sl]) for obj, (tracks, valid) in whole.items()}
            tracked = {obj: int(valid.all(axis=0).sum()) for obj, (_, valid) in completed.items()}
            lost = [obj for obj, n in tracked.items() if n < MIN_TRACKED_PARTICLES]
            if lost and skipped is not None:
                skipped.append({"episode": episode_index, "phase": action, "objects": lost,
                                "tracked_particles": {obj: tracked[obj] for obj in lost}})
                continue
            cup = prepare_target_cloud(*completed[target], N, rng)
            track = prepare_moving_track(*completed[moving], N, T, rng)
            track_cup, _ = g.to_cup_frame(track, cup, cup_centre)
            cup_cup, _ = g.to_cup_frame(cup, cup, cup_centre)
        except g.GeometryError as exc:
            raise ParticleDataError(f"{where}, phase {action!r}: {exc}") from None
        samples.append(PreparedSample(track=track_cup, target=cup_cup, action=action, source_episode=episode_index,
                                      request=episode.request))
    return samples


@dataclass
class PrepareReport:
    samples: int
    train_demos: list[int]
    val_demos: list[int]
    table: str
    cleaning: dict = field(default_factory=dict)  # {phase: {object: kept / dropped by reason}} (quality.cleaning_counts)
    skipped: list = field(default_factory=list)  # phases left out: the tracker lost an object (prepare_episode)


def split_demonstrations(num_demos: int, num_val: int, seed: int) -> tuple[list[int], list[int]]:
    """Seeded split of demonstration indices into (train, validation)."""
    if not (0 <= num_val < num_demos):
        raise ParticleDataError(
            f"validation split: {num_val} held-out demonstrations of {num_demos}; pass --val-demos between 0 and {num_demos - 1}"
        )
    perm = np.random.default_rng(seed).permutation(num_demos)
    return sorted(perm[num_val:].tolist()), sorted(perm[:num_val].tolist())


def prepare_dataset(raw_root, output_root, repo_id: str, *, N: int = 25, T: int = 100, val_demos: int = 9,
                    seed: int = 0, moving: str = "bottle", target: str = "cup", overwrite: bool = False,
                    cup_centre: str = "mean", strict: bool = False):
    """Prepare every demonstration of a raw dataset; returns ``(dataset, report)``. ``cup_centre``:
    the cup frame's origin (:data:`~lerobot_particle.geometry.CUP_CENTRES`), kept in ``meta/particle.json``
    (``source.cup_centre``) so that a policy trained on it reads its observations the same way.
    A phase whose object the tracker lost is left out, listed in the report and in
    ``source.skipped_phases`` (``strict``: an error instead)."""
    _check_prepare_arguments(raw_root, output_root, repo_id, N=N, T=T, val_demos=val_demos, seed=seed, moving=moving,
                             target=target, overwrite=overwrite, cup_centre=cup_centre)
    meta, episodes = load_raw_episodes(raw_root)
    if meta.frame != "world":
        raise ParticleDataError(f"{raw_root}: particles are in frame {meta.frame!r}; prepare needs the z-up 'world' frame")
    rng = np.random.default_rng(seed)
    train, val = split_demonstrations(len(episodes), val_demos, seed)
    samples, sample_demo, cleaning, skipped = [], [], {}, []
    for i, ep in enumerate(episodes):
        whole = complete_episode(ep, (moving, target))
        add_counts(cleaning, cleaning_counts({o: t for o, (t, _) in whole.items()}, {o: v for o, (_, v) in whole.items()},
                                             ep.phases, (moving, target), measured=ep.valid))
        for s in prepare_episode(ep, rng, N=N, T=T, moving=moving, target=target, episode_index=i, cup_centre=cup_centre,
                                 skipped=None if strict else skipped, completed=whole):
            samples.append(s)
            sample_demo.append(i)
    train_set = set(train)
    split = {"train": [k for k, d in enumerate(sample_demo) if d in train_set],
             "validation": [k for k, d in enumerate(sample_demo) if d not in train_set]}
    by_action: dict[str, list[np.ndarray]] = {}
    distances: dict[str, list[float]] = {}
    requests: dict[str, list[np.ndarray]] = {}
    for k in split["train"]:
        s = samples[k]
        by_action.setdefault(s.action, []).append(g.trajectory_features(s.track, s.target))
        distances.setdefault(s.action, []).append(g.initial_distance(s.track[0], s.target))
        if s.request is not None:
            requests.setdefault(s.action, []).append(np.asarray(s.request, dtype=np.float64)[:2])
    missing = [a for a in ACTIONS if len(by_action.get(a, [])) < 2]
    if missing:
        raise ParticleDataError(f"{raw_root}: fewer than 2 training samples for actions {missing}; collect more demonstrations")
    stats = g.fit_feature_stats({a: np.stack(f) for a, f in by_action.items()}, distances,
                                pour_points_of(samples[k] for k in split["train"]),
                                {a: np.stack(r) for a, r in requests.items()} if requests else None)
    source = {"raw_dataset": str(Path(raw_root)), "raw_source": meta.source, "seed": seed, "N": N, "T": T,
              "order": {"axes": list(g.ORDER_AXES), "y_down": g.ORDER_Y_DOWN}, "cup_centre": cup_centre,
              "cleaning": cleaning, "skipped_phases": skipped}
    ds = write_prepared_dataset(samples, output_root, repo_id, feature_stats=stats, splits=split, source=source,
                                moving=moving, target=target, overwrite=overwrite)
    return ds, PrepareReport(samples=len(samples), train_demos=train, val_demos=val, table=feature_stats_table(stats),
                             cleaning=cleaning, skipped=skipped)


def _whole(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def _check_prepare_arguments(raw_root, output_root, repo_id, *, N, T, val_demos, seed, moving, target, overwrite,
                             cup_centre="mean") -> None:
    """Input validation of :func:`prepare_dataset`, before anything is read or written."""
    if cup_centre not in g.CUP_CENTRES:
        raise ParticleUsageError(f"cup_centre (--cup-centre) {cup_centre!r}: expected one of {list(g.CUP_CENTRES)}")
    for name, flag, value, low in (("N", "--points", N, 3), ("T", "--timesteps", T, 2), ("val_demos", "--val-demos", val_demos, 0),
                                   ("seed", "--seed", seed, 0)):
        if not _whole(value) or value < low:
            raise ParticleUsageError(f"{name} ({flag}) {value!r}: expected an integer >= {low}")
    if moving == target:
        raise ParticleUsageError(f"moving and target are both {moving!r}; they are two different objects")
    check_repo_id(repo_id)
    raw = Path(raw_root)
    if not raw.is_dir():
        raise ParticleDataError(f"{raw}: no such raw dataset folder" if not raw.exists() else f"{raw}: a file, not a raw dataset folder")
    check_output_path(output_root, "--output", inputs={"raw dataset (--raw)": raw_root})
    check_output(output_root, overwrite)
