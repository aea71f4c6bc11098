"""``lerobot-particle view``: particle tracks and plans in 3D over time.

A :class:`ParticleScene` gathers what to show (moving point sets per frame, static clouds,
object poses, a caption per frame) from a raw dataset, a prepared dataset or a plan; it is
then written as a rerun recording (``.rrd``, what ``lerobot-dataset-viz`` uses; the optional
``viz`` extra) and/or drawn with matplotlib as a PNG of key frames or an MP4.

Frames: raw datasets in their own frame (world, z up, metres); prepared samples and plans in
the cup frame (origin at the cup cloud's mean at t = 0, world axes).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .data.errors import ParticleDataError

#: RGB (0-255) per layer kind; the legend names the layers.
COLOURS = {"bottle": (40, 110, 220), "cup": (220, 60, 40), "selected": (20, 160, 60), "ground truth": (120, 120, 120),
           "candidate": (200, 170, 60), "observed": (40, 110, 220)}
DEFAULT_COLOUR = (150, 80, 200)


class ViewerError(ParticleDataError):
    """Nothing to show, or the viewer's optional dependency is missing."""


@dataclass
class ParticleScene:
    """What one view shows.

    ``moving``: name -> (T, n, 3) points per frame (NaN rows are not drawn: invalid readings);
    ``static``: name -> (n, 3) clouds shown throughout; ``poses``: name -> (T, 4, 4) object
    poses (drawn as axes); ``captions``: one text per frame (e.g. the phase); metres.
    """

    title: str
    moving: dict[str, np.ndarray] = field(default_factory=dict)
    static: dict[str, np.ndarray] = field(default_factory=dict)
    poses: dict[str, np.ndarray] = field(default_factory=dict)
    captions: list[str] | None = None

    @property
    def num_frames(self) -> int:
        lengths = [len(v) for v in self.moving.values()] + [len(v) for v in self.poses.values()]
        return max(lengths, default=1)

    def colour(self, name: str) -> tuple[int, int, int]:
        return COLOURS.get(name, COLOURS.get(name.split("/")[0].rstrip("s"), DEFAULT_COLOUR))

    def points_at(self, name: str, t: int) -> np.ndarray:
        """The finite points of layer ``name`` at frame ``t`` (its last frame once it has ended)."""
        track = self.moving[name]
        pts = track[min(t, len(track) - 1)]
        return pts[np.isfinite(pts).all(axis=1)]


# --- scenes ----------------------------------------------------------------------------



def _dataset_name(root, kind: str) -> str:
    """'prepared' for a folder named so, 'prepared pour_v2' for another: the kind said once."""
    name = Path(root).resolve().name
    return name if kind in name else f"{kind} {name}"

def scene_from_raw(root, episode: int = 0) -> ParticleScene:
    """A raw demonstration: every object's tracked particles (invalid readings hidden), the phase as caption."""
    from .data.raw import load_raw_episodes

    meta, episodes = load_raw_episodes(root)
    _check_index(episode, len(episodes), "episode", root)
    ep = episodes[episode]
    moving = {name: np.where(ep.valid[name][..., None], ep.tracks[name], np.nan) for name in ep.tracks}
    captions = [f"episode {episode}, frame {t}: {phase}" for t, phase in enumerate(ep.phases)]
    return ParticleScene(title=f"{_dataset_name(root, 'raw')} episode {episode} ({meta.frame} frame)", moving=moving,
                         captions=captions)


def scene_from_prepared(root, sample: int = 0) -> ParticleScene:
    """A prepared sample: the moving object's (T, N, 3) track and the target cloud, cup frame."""
    from .data import load_particle_meta
    from .policy.validation import load_prepared_episodes

    eps = load_prepared_episodes(root)
    _check_index(sample, len(eps.tracks), "sample", root)
    meta = load_particle_meta(root)
    return ParticleScene(title=f"{_dataset_name(root, 'prepared')} sample {sample}: {eps.tasks[sample]} (cup frame)",
                         moving={meta.moving: eps.tracks[sample]}, static={meta.target: eps.targets[sample]},
                         captions=[f"{eps.tasks[sample]}, t = {t}" for t in range(eps.tracks.shape[1])])


def scene_from_plan(policy, root, sample: int = 0, *, num_candidates: int | None = None, seed: int = 0,
                    show_candidates: int = 5) -> ParticleScene:
    """The policy's plan for a prepared sample's frame-0 clouds: candidates, the selected (and
    corrected) track, its rigid poses (PCA + Kabsch-Umeyama), the ground truth and the cup, all
    in the sample's cup frame, frame by frame."""
    import torch

    from .policy.validation import load_prepared_episodes

    eps = load_prepared_episodes(root)
    _check_index(sample, len(eps.tracks), "sample", root)
    task = eps.tasks[sample]
    res = policy.plan(eps.tracks[sample, 0][None], eps.targets[sample][None], [task], num_candidates=num_candidates,
                      generator=torch.Generator().manual_seed(seed))[0]
    # the sample's cup frame is the plan's world frame; candidates and track are relative to the cup centre
    c = res.cup_centre
    moving = {f"candidates/{k}": cand + c for k, cand in enumerate(res.candidates[:show_candidates])}
    moving["selected"] = res.plan.track + c
    moving["ground truth"] = eps.tracks[sample]
    # the selected track's rigid poses, on the tracks' timeline (the executed ones are anchored and retimed)
    poses = res.plan.poses.copy()
    poses[:, :3, 3] += c
    scores = res.plan.scores
    title = (f"plan for sample {sample} ({task}): candidate {res.plan.index} of {len(res.candidates)} selected, "
             f"D_M^2 = {scores[res.plan.index]:.2f} (cup frame)")
    return ParticleScene(title=title, moving=moving, static={"cup": eps.targets[sample]}, poses={"bottle pose": poses},
                         captions=[f"{task}, step {t}" for t in range(len(poses))])


def _check_index(i: int, n: int, what: str, root) -> None:
    if not 0 <= i < n:
        raise ViewerError(f"{root}: {what} {i} out of range; it has {n} ({what}s 0 to {n - 1})")


# --- rerun -----------------------------------------------------------------------------


def _rerun():
    try:
        import rerun as rr
    except ImportError:
        raise ViewerError("rerun is not installed; install the viewer extra: pip install 'lerobot_policy_particle[viz]'") from None
    return rr


def write_rrd(scene: ParticleScene, path, *, spawn: bool = False) -> Path:
    """Write the scene as a rerun recording at ``path`` (timeline ``frame``); ``spawn`` also opens the viewer."""
    rr = _rerun()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream("lerobot_particle")
    if spawn:
        rec.spawn()
    rec.save(str(path))
    rec.log("title", rr.TextDocument(scene.title), static=True)
    for name, cloud in scene.static.items():
        rec.log(f"world/{name}", rr.Points3D(cloud, colors=[scene.colour(name)], radii=0.004), static=True)
    for t in range(scene.num_frames):
        rec.set_time("frame", sequence=t)
        for name in scene.moving:
            rec.log(f"world/{name}", rr.Points3D(scene.points_at(name, t), colors=[scene.colour(name)], radii=0.004))
        for name, poses in scene.poses.items():
            T = poses[min(t, len(poses) - 1)]
            rec.log(f"world/{name}", rr.Arrows3D(origins=np.repeat(T[None, :3, 3], 3, 0), vectors=0.05 * T[:3, :3].T,
                                                 colors=[(255, 0, 0), (0, 255, 0), (0, 0, 255)]))
        if scene.captions:
            rec.log("caption", rr.TextLog(scene.captions[min(t, len(scene.captions) - 1)]))
    rec.flush()
    rec.disconnect()
    return path


def read_rrd_points(path) -> dict[str, dict[int | None, np.ndarray]]:
    """Read back the ``Points3D`` positions of a recording: entity path -> frame (None: static) -> (n, 3)."""
    import warnings

    _rerun()
    from rerun.recording import load_recording

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        recording = load_recording(str(path))
    out: dict[str, dict[int | None, np.ndarray]] = {}
    for chunk in recording.chunks():
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if "Points3D:positions" not in names:
            continue
        frames = batch.column("frame").to_pylist() if "frame" in names else [None] * batch.num_rows
        positions = batch.column("Points3D:positions").to_pylist()
        entity = chunk.entity_path
        for frame, pts in zip(frames, positions):
            out.setdefault(entity, {})[frame] = np.asarray(pts, dtype=np.float64).reshape(-1, 3)
    return out


# --- matplotlib ------------------------------------------------------------------------


def _draw(ax, scene: ParticleScene, t: int, lims) -> None:
    drawn = set()
    for name, cloud in scene.static.items():
        ax.scatter(*cloud.T, s=4, color=np.array(scene.colour(name)) / 255, label=name)
    for name in scene.moving:
        pts = scene.points_at(name, t)
        group = name.split("/")[0]
        faint = group == "candidates"
        ax.scatter(*pts.T, s=2 if faint else 5, alpha=0.35 if faint else 0.9, color=np.array(scene.colour(name)) / 255,
                   label=None if group in drawn else group)
        drawn.add(group)
    for poses in scene.poses.values():
        T = poses[min(t, len(poses) - 1)]
        for k, c in enumerate(("r", "g", "b")):
            ax.quiver(*T[:3, 3], *(0.05 * T[:3, k]), color=c, lw=1.2)
    lo, hi = lims
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    caption = scene.captions[min(t, len(scene.captions) - 1)] if scene.captions else f"frame {t}"
    ax.set_title(caption, fontsize=9)


def _limits(scene: ParticleScene):
    pts = [v.reshape(-1, 3) for v in scene.moving.values()] + list(scene.static.values())
    allp = np.concatenate(pts) if pts else np.zeros((1, 3))
    allp = allp[np.isfinite(allp).all(axis=1)]
    if not len(allp):
        raise ViewerError(f"{scene.title}: no valid point to draw")
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    pad = 0.05 * max(float((hi - lo).max()), 1e-3)
    return lo - pad, hi + pad


def render_png(scene: ParticleScene, path, *, frames: int = 4) -> Path:
    """Key frames (evenly spaced) side by side with a legend, PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lims = _limits(scene)
    ts = np.unique(np.linspace(0, scene.num_frames - 1, max(1, frames)).round().astype(int))
    fig = plt.figure(figsize=(3.6 * len(ts), 4.2))
    for i, t in enumerate(ts):
        _draw(fig.add_subplot(1, len(ts), i + 1, projection="3d"), scene, int(t), lims)
    handles, labels = fig.axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=max(1, len(labels)), fontsize=8, markerscale=3)
    fig.suptitle(scene.title, fontsize=10, wrap=True)
    fig.tight_layout(rect=(0, 0.06, 1, 0.93))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def render_mp4(scene: ParticleScene, path, *, fps: int = 10, size_px: tuple[int, int] = (640, 480)) -> Path:
    """Every frame, one after the other, as an H.264 (or MPEG-4) video through PyAV."""
    import av
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lims = _limits(scene)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    w, h = size_px
    fig = plt.figure(figsize=(w / 100, h / 100), dpi=100)
    with av.open(str(path), "w") as container:
        codec = "libx264" if "libx264" in av.codecs_available else "mpeg4"
        stream = container.add_stream(codec, rate=fps)
        stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
        for t in range(scene.num_frames):
            fig.clf()
            _draw(fig.add_subplot(projection="3d"), scene, t, lims)
            fig.canvas.draw()
            rgb = np.asarray(fig.canvas.buffer_rgba())[..., :3]
            for packet in stream.encode(av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    plt.close(fig)
    return path
