"""``lerobot-particle collect``: human demonstrations in ``PourHuman-v0`` -> raw dataset.

Each demonstration: a random configuration of the 24-cell grid, rendered as an RGB-D video
by the front camera (``image_hw``, 240 x 320 pixels by default) at :data:`CAMERA_FPS` (20 frames
a second: the scripted human turns the bottle by up to ~40° in a tenth of a second, which
optical flow cannot follow), of which the dataset keeps :data:`DATASET_FPS` (10, every second
frame, as before); the first frame's segmentation gives the object masks (standing in for the thesis'
detector and SAM); particles are seeded on a grid inside each mask and followed by one of two
trackers (``tracker``):

- ``"pixel"`` (default): :class:`~lerobot_particle.data.pixel_tracker.PixelTracker`, which
  reads only the colour frames, the noisy depth frames and the camera model;
- ``"simulated"``: :class:`~lerobot_particle.sim.tracker.SimulatedTracker`, the objects' true
  poses plus a noise model (at 120 x 160 pixels, as the datasets before the pixel tracker).

Every demonstration also measures its tracks against the simulator's truth
(:func:`tracking_errors`): the seed pixel's surface point, lifted with the true depth, carried
by the object's true motion. Each frame carries the demonstrator's phase label.

Demonstration ``i`` draws everything random (its configuration, the depth and tracker noise)
from its own generator, :func:`demo_rng` ``(seed, i)``, and resets the env with its own seed:
it is the same whichever process records it and however many demonstrations are collected,
so ``--workers`` spreads the demonstrations over processes without changing the dataset.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..data.atomic_write import check_output
from ..data.camera import CameraModel
from ..data.errors import ParticleDataError
from ..data.perception import LabelSegmenter, seed_particles, seed_pixels_in_mask
from ..data.pixel_tracker import PixelTracker, PixelTrackerConfig, depth_at
from ..data.plane_segmenter import TablePlaneSegmenter
from ..data.raw import RawEpisode, write_raw_dataset
from ..errors import check_repo_id
from .tracker import SimulatedTracker, TrackerNoise

OBJECTS = ("bottle", "cup")
TRACKERS = ("pixel", "simulated")
SEGMENTERS = ("buffer", "plane")
#: (height, width) of the rendered frames when ``image_hw`` is left out, per tracker
DEFAULT_IMAGE_HW = {"pixel": (240, 320), "simulated": (120, 160)}
#: frames a second the camera records, per tracker; the dataset keeps DATASET_FPS of them
CAMERA_FPS = {"pixel": 20, "simulated": 10}
DATASET_FPS = 10
#: a demonstration whose simulation faults (gym_pour's fault detector: a full bottle's grain pushed through its
#: wall) is recorded again from the next env seed, at most this many times; the retries are counted in the
#: dataset's source (``fault_retries``)
FAULT_RETRIES = 3


class SimulationFaultError(ParticleDataError):
    """The simulator faulted during a demonstration (gym_pour's ``info["sim_fault"]``)."""


@dataclass
class CollectConfig:
    num_demos: int = 50
    seed: int = 0
    particles: dict = field(default_factory=lambda: {"bottle": 160, "cup": 120})
    image_hw: tuple | None = None  # (height, width) pixels; None: DEFAULT_IMAGE_HW[tracker]
    n_grains: int = 60
    cup: str = "original"
    bottle: str = "original"
    configurations: list | None = None  # names or indices; None: all 24
    # objects uniformly within this many metres (per axis) of their grid points; up to 0.10: off the grid
    position_jitter_m: float = 0.003
    # gym_pour's placement: "grid" (the configurations' grid points, jittered) or "table" (anywhere on the
    # table but its held-out corner, where no demonstration stands; gym_pour/placement.py)
    placement: str = "grid"
    # what stands in the way of each demonstration: one of these drawn per demonstration ("none": nothing;
    # gym_pour/obstacles.py: "box", "bottle", "shelf"), so that the human's detours are in the data; (): nothing
    obstacles: tuple = ()
    # the amount asked (beyond the thesis, its 6.3): one fill level (share of the bottle's capacity, instead of
    # n_grains) and one share of the content to pour drawn per demonstration; the dataset then carries each
    # demonstration's request (observation.pour_request), on which the policy trained on it is conditioned.
    # (): n_grains grains, all of it poured, and no request in the dataset
    fills: tuple = ()
    pour_amounts: tuple = ()
    noise: TrackerNoise = field(default_factory=TrackerNoise)
    tracker: str = "pixel"
    pixel: PixelTrackerConfig = field(default_factory=PixelTrackerConfig)
    appearance: str = "default"  # gym_pour.scene.APPEARANCES: "default" (printed objects), "plain", ...
    # first-frame masks: "buffer" (the simulator's segmentation, standing in for the thesis' detector and
    # SAM) or "plane" (data.plane_segmenter: the table's plane from depth, then connected components)
    segmenter: str = "buffer"

    def __post_init__(self):
        if self.segmenter not in SEGMENTERS:
            raise ParticleDataError(f"segmenter (--segmenter) {self.segmenter!r}: expected one of {list(SEGMENTERS)}")
        if self.tracker not in TRACKERS:
            raise ParticleDataError(f"tracker (--tracker) {self.tracker!r}: expected one of {list(TRACKERS)}")
        if self.image_hw is None:
            self.image_hw = DEFAULT_IMAGE_HW[self.tracker]
        self.image_hw = tuple(self.image_hw)
        def whole(v) -> bool:
            return isinstance(v, (int, np.integer)) and not isinstance(v, bool)

        if not whole(self.num_demos) or self.num_demos < 1:
            raise ParticleDataError(f"num_demos (--demos) {self.num_demos!r}: expected at least 1")
        if not whole(self.seed) or self.seed < 0:
            raise ParticleDataError(f"seed (--seed) {self.seed!r}: expected an integer >= 0")
        if not whole(self.n_grains) or self.n_grains < 1:
            raise ParticleDataError(f"n_grains (--grains) {self.n_grains!r}: expected an integer >= 1")
        if not isinstance(self.particles, dict) or set(self.particles) != set(OBJECTS) or not all(
                whole(n) and n >= 3 for n in self.particles.values()):
            raise ParticleDataError(f"particles {self.particles!r}: expected {{'bottle': n, 'cup': m}} with n, m >= 3")
        if len(self.image_hw) != 2 or not all(whole(v) and v >= 8 for v in self.image_hw):
            raise ParticleDataError(f"image_hw {self.image_hw!r}: expected (height, width) of at least 8 pixels each")
        if self.configurations is not None and len(self.configurations) == 0:
            raise ParticleDataError("configurations (--configurations): an empty list; name at least one (e.g. A1->C1) "
                                    "or leave the option out for all 24")
        from gym_pour.tasks import MAX_POSITION_JITTER_M

        if isinstance(self.position_jitter_m, bool) or not isinstance(self.position_jitter_m, (int, float)) or not (
                0.0 <= self.position_jitter_m <= MAX_POSITION_JITTER_M):
            raise ParticleDataError(f"position_jitter_m (--position-jitter) {self.position_jitter_m!r}: expected metres "
                                    f"in [0, {MAX_POSITION_JITTER_M:.2f}] (0.003: around the grid points; "
                                    f"{MAX_POSITION_JITTER_M:.2f}: anywhere between them)")
        if self.placement not in ("grid", "table"):
            raise ParticleDataError(f"placement (--placement) {self.placement!r}: expected 'grid' or 'table' (demonstrations "
                                    "never stand in the held-out corner, 'table_held_out')")
        if self.placement == "table" and self.configurations is not None:
            raise ParticleDataError("--configurations names grid configurations; a 'table' placement draws both objects "
                                    "anywhere on the table: leave --configurations out")
        self.obstacles = tuple(self.obstacles)
        from gym_pour.obstacles import OBSTACLES

        unknown = [k for k in self.obstacles if k not in ("none", *OBSTACLES)]
        if unknown:
            raise ParticleDataError(f"obstacles (--obstacles) {unknown}: expected some of {['none', *OBSTACLES]}")
        from gym_pour.tasks import MAX_FILL, MAX_POUR_AMOUNT, MIN_FILL, MIN_POUR_AMOUNT

        self.fills, self.pour_amounts = tuple(self.fills), tuple(self.pour_amounts)
        for flag, values, lo, hi in (("--fills", self.fills, MIN_FILL, MAX_FILL),
                                     ("--pour-amounts", self.pour_amounts, MIN_POUR_AMOUNT, MAX_POUR_AMOUNT)):
            bad = [v for v in values if isinstance(v, bool) or not isinstance(v, (int, float)) or not lo <= v <= hi]
            if bad:
                raise ParticleDataError(f"{flag.strip('-').replace('-', '_')} ({flag}) {bad}: expected shares in "
                                        f"[{lo:g}, {hi:g}]")
        if not isinstance(self.noise, TrackerNoise):
            raise ParticleDataError(f"noise: expected a TrackerNoise, got {type(self.noise).__name__}")
        if not isinstance(self.pixel, PixelTrackerConfig):
            raise ParticleDataError(f"pixel: expected a PixelTrackerConfig, got {type(self.pixel).__name__}")


def camera_model(env) -> CameraModel:
    info = env.unwrapped.camera_info()
    return CameraModel(K=info["K"], dist=info["distortion"], T_world_cam=info["T_world_cam"],
                       width=info["width"], height=info["height"])


def demo_rng(seed: int, index: int) -> np.random.Generator:
    """The random generator of demonstration ``index`` of a collection with ``seed``."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(index)]))


def demo_env_seed(seed: int, index: int) -> int:
    """The env-reset seed of demonstration ``index`` (the demonstrator's motion and the scene)."""
    return int(seed) * 100_003 + int(index)


def tracking_errors(tracks: dict, valid: dict, seed_uv: dict, depth0_true_m, poses: list[dict],
                    camera: CameraModel) -> dict:
    """Per object, the error (metres) of every valid reading against the simulator's truth.

    The truth of a particle seeded in the first frame: its seed pixel lifted with the true
    first-frame depth (NaN on a silhouette edge, where the truth is ambiguous), carried by the
    object's true motion
    (``poses``: per frame {object: 4x4 T_world_object}). Returns {object: (K,) errors}."""
    from ..data.camera import lift_uvd

    out = {}
    for name, trk in tracks.items():
        uv = seed_uv[name]  # NaN rows: particles seeded after the first frame, not measured here
        d = depth_at(np.asarray(depth0_true_m, dtype=np.float64), uv, 0.015)
        anchor = lift_uvd(np.concatenate([uv, d[:, None]], axis=1), camera)
        T0_inv = np.linalg.inv(poses[0][name])
        motion = np.stack([p[name] @ T0_inv for p in poses])  # (T, 4, 4)
        truth = np.einsum("tij,nj->tni", motion[:, :3, :3], anchor) + motion[:, None, :3, 3]
        err = np.linalg.norm(trk - truth, axis=2)
        keep = valid[name] & np.isfinite(err)
        out[name] = err[keep]
    return out


def record_demo(env, rng: np.random.Generator, cfg: CollectConfig, seed: int, configuration,
                obstacle: str | None = None, request: tuple | None = None) -> RawEpisode:
    """Run one human demonstration, render it and track its objects (``cfg.tracker``); ``obstacle``:
    what stands in the way (None: nothing); ``request``: (fill level or None for ``cfg.n_grains``, share
    to pour) asked of the human, recorded in the episode (None: n_grains, all of it, no request)."""
    import gym_pour
    from gym_pour.perception import noisy_depth

    base = env.unwrapped
    fill, share = request if request is not None else (None, 1.0)
    obs, info = env.reset(seed=seed, options={"configuration": configuration,
                                              **({"n_grains": cfg.n_grains} if fill is None else {"fill": float(fill)}),
                                              "pour_amount": float(share), "cup": cfg.cup, "bottle": cfg.bottle,
                                              "position_jitter_m": float(cfg.position_jitter_m),
                                              "placement": cfg.placement, "obstacle": obstacle})
    camera = camera_model(env)
    label_of = {name: gym_pour.scene.LABELS[name] for name in OBJECTS}
    segmenter = LabelSegmenter(label_of)
    rgb, depth, labels = base.render_views()
    depth0 = depth
    if cfg.segmenter == "plane":
        masks = TablePlaneSegmenter(camera, objects=OBJECTS).segment(
            rgb, noisy_depth(depth, demo_rng(seed, 1 << 20), cfg.noise.depth_std_at_1m_m, cfg.noise.invalid_depth_prob))
    else:
        masks = segmenter.set_labels(labels).segment(rgb, depth)
    for name, mask in masks.items():
        if not mask.any():
            raise ParticleDataError(f"demo seed {seed}: the {name} is not visible in the first frame ({configuration})")

    def poses(inf: dict) -> dict:
        return {"bottle": inf["T_world_bottle"], "cup": inf["T_world_cup"]}

    true_poses = [poses(info)]
    tracker_s = 0.0
    if cfg.tracker == "pixel":
        def sensed(d):  # the depth camera: noise growing with z², and invalid pixels
            return noisy_depth(d, rng, cfg.noise.depth_std_at_1m_m, cfg.noise.invalid_depth_prob)

        tracker = PixelTracker(camera, cfg.pixel, seed=int(rng.integers(2**31)))
        t0 = time.perf_counter()
        frames = [tracker.start(rgb, sensed(depth), masks, cfg.particles)]
        tracker_s += time.perf_counter() - t0
        seed_uv = dict(tracker.seed_pixels)
    else:
        depth_seen = noisy_depth(depth, rng, cfg.noise.depth_std_at_1m_m)
        seeds = seed_particles(masks, depth_seen, camera, cfg.particles)
        seed_uv = {name: seed_pixels_in_mask(masks[name], n) for name, n in cfg.particles.items()}
        tracker = SimulatedTracker(camera, cfg.noise, rng)
        tracker.start(seeds, poses(info), num_frames_hint=env.spec.max_episode_steps if env.spec else 150)
        frames = [tracker.observe(poses(info), depth, labels, label_of)]
    phases = [info["phase"]]
    keep_every, step = CAMERA_FPS[cfg.tracker] // DATASET_FPS, 0
    action = base.bottle_pose()  # ignored by the human demonstrator
    while True:
        obs, _, terminated, truncated, info = env.step(action)
        if info.get("sim_fault"):
            raise SimulationFaultError(f"demo seed {seed}: simulation fault {info['sim_fault']!r} ({configuration})")
        step += 1
        if cfg.tracker == "pixel":
            rgb, depth, _ = base.render_views(segmentation=False)  # the masks were the first frame's
            d = sensed(depth)
            t0 = time.perf_counter()
            reading = tracker.step(rgb, d)
            tracker_s += time.perf_counter() - t0
        else:
            rgb, depth, labels = base.render_views()
            reading = tracker.observe(poses(info), depth, labels, label_of)
        if step % keep_every == 0:
            frames.append(reading)
            true_poses.append(poses(info))
            phases.append(info["phase"])
        if terminated or truncated:
            break
    tracks = {n: np.stack([f[n][0] for f in frames]) for n in OBJECTS}
    valid = {n: np.stack([f[n][1] for f in frames]) for n in OBJECTS}
    errors = tracking_errors(tracks, valid, seed_uv, depth0, true_poses, camera)
    return RawEpisode(tracks=tracks, valid=valid, phases=phases,
                      request=None if request is None else np.array([info["fill"], share, base.n_grains], dtype=np.float64),
                      info={"seed": seed, "configuration": info["configuration"] if "configuration" in info else str(configuration),
                            "outcome": info.get("outcome"), "grains": info.get("grains"), "obstacle": obstacle,
                            "tracking_errors_m": errors, "tracker_s": tracker_s,
                            "first_frame_particles": {n: np.isfinite(seed_uv[n]).all(axis=1) for n in OBJECTS}})


def record_demo_at(env, cfg: CollectConfig, configs: list, index: int) -> RawEpisode:
    """Demonstration ``index`` of the collection ``cfg``: its configuration and noise from
    :func:`demo_rng`, its env seed from :func:`demo_env_seed`."""
    rng = demo_rng(cfg.seed, index)
    configuration = configs[int(rng.integers(len(configs)))]
    obstacle = cfg.obstacles[int(rng.integers(len(cfg.obstacles)))] if cfg.obstacles else "none"
    request = None
    if cfg.fills or cfg.pour_amounts:  # drawn after the rest: a collection without a request draws as before
        fill = cfg.fills[int(rng.integers(len(cfg.fills)))] if cfg.fills else None
        request = (fill, cfg.pour_amounts[int(rng.integers(len(cfg.pour_amounts)))] if cfg.pour_amounts else 1.0)
    for retry in range(FAULT_RETRIES + 1):
        try:  # a retry draws its noise afresh from the next stream, so that the demonstration stays reproducible
            ep = record_demo(env, rng if retry == 0 else demo_rng(cfg.seed, index + retry * (1 << 24)), cfg,
                             demo_env_seed(cfg.seed, index) + retry * (1 << 24), configuration,
                             None if obstacle == "none" else obstacle, request)
        except SimulationFaultError:
            if retry == FAULT_RETRIES:
                raise
            continue
        ep.info["fault_retries"] = retry
        return ep


def _make_env(cfg: CollectConfig):
    import gymnasium as gym

    import gym_pour  # noqa: F401  (registers the envs)
    from gym_pour.tasks import task_for

    fps = CAMERA_FPS[cfg.tracker]
    steps = task_for(None).max_episode_steps * fps // DATASET_FPS
    return gym.make("gym_pour/PourHuman-v0", image_size=tuple(cfg.image_hw), obs_every=0, appearance=cfg.appearance,
                    control_hz=fps, max_episode_steps=steps)


_WORKER: tuple | None = None  # (env, cfg, configs) of a worker process


def _init_worker(cfg: CollectConfig, configs: list) -> None:
    global _WORKER
    _WORKER = (_make_env(cfg), cfg, configs)


def _worker_record(index: int) -> RawEpisode:
    env, cfg, configs = _WORKER
    return record_demo_at(env, cfg, configs, index)


def collect_human_demos(output, cfg: CollectConfig, *, repo_id: str = "local/pour_human_raw", overwrite: bool = False,
                        progress: bool = True, workers: int = 1):
    """Collect ``cfg.num_demos`` demonstrations into a raw particle-track dataset at ``output``.

    ``workers``: processes that record demonstrations (1: this process); the dataset is the
    same for any number (each demonstration has its own seeds, :func:`demo_rng`)."""
    import gym_pour

    # everything checkable is checked before the simulator starts
    check_repo_id(repo_id)
    check_output(output, overwrite)
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ParticleDataError(f"workers (--workers) {workers!r}: expected an integer >= 1")
    for name in cfg.configurations or ():
        gym_pour.get_configuration(name)  # PourEnvError listing the valid names
    for what, name, valid in (("cup", cfg.cup, gym_pour.CUP_VARIANTS), ("bottle", cfg.bottle, gym_pour.BOTTLE_VARIANTS)):
        if name not in valid:
            raise ParticleDataError(f"{what} (--{what}) {name!r}: unknown; valid: {sorted(valid)}")
    configs = list(cfg.configurations or gym_pour.configuration_names())
    env = _make_env(cfg)
    camera, fps = camera_model(env), DATASET_FPS
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.num_demos, desc="human demos", unit="demo")
    stats = {"outcomes": {}, "seconds": 0.0, "workers": min(int(workers), cfg.num_demos)}
    t0 = time.perf_counter()
    pool = None
    if stats["workers"] > 1:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        env.close()  # the workers simulate; this process only writes
        pool = ProcessPoolExecutor(stats["workers"], mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_init_worker, initargs=(cfg, configs))
        recorded = pool.map(_worker_record, range(cfg.num_demos))  # in order, as they are written
    else:
        recorded = (record_demo_at(env, cfg, configs, i) for i in range(cfg.num_demos))

    errors = {name: [] for name in OBJECTS}
    readings = {name: [0, 0] for name in OBJECTS}  # valid, all
    tracker_s = []

    def episodes():
        for ep in recorded:
            stats["outcomes"][ep.info["outcome"]] = stats["outcomes"].get(ep.info["outcome"], 0) + 1
            source["fault_retries"] = stats["fault_retries"] = stats.get("fault_retries", 0) + ep.info["fault_retries"]
            for name in OBJECTS:
                errors[name].append(ep.info["tracking_errors_m"][name])
                first = ep.info["first_frame_particles"][name]
                readings[name][0] += int(ep.valid[name][:, first].sum())
                readings[name][1] += int(ep.valid[name][:, first].size)
            tracker_s.append(ep.info["tracker_s"])
            yield ep
        # the last demonstration is in: the summary joins the metadata written after the loop
        source["tracking"] = stats["tracking"] = tracking_summary()

    def tracking_summary() -> dict:
        out = {"reference": "the particles seeded in the first frame: the seed pixel's surface point (true "
                            "first-frame depth) moved by the object's true motion; valid_share over their readings",
               "tracker_s_per_demo": float(np.mean(tracker_s)) if cfg.tracker == "pixel" else None}
        for name in (*OBJECTS, "all"):
            e = np.concatenate([np.concatenate(errors[n]) for n in (OBJECTS if name == "all" else (name,))])
            v = [sum(readings[n][i] for n in (OBJECTS if name == "all" else (name,))) for i in (0, 1)]
            out[name] = {"median_mm": float(np.median(e) * 1000) if e.size else None,
                         "p95_mm": float(np.percentile(e, 95) * 1000) if e.size else None,
                         "valid_share": v[0] / max(v[1], 1), "readings": v[1]}
        return out

    tracker = ({"tracker": "PixelTracker", "pixel_tracker": cfg.pixel.to_dict()} if cfg.tracker == "pixel"
               else {"tracker": "SimulatedTracker"})
    source = {"kind": "simulation", "env": "gym_pour/PourHuman-v0", **tracker, "image_hw": list(cfg.image_hw),
              "appearance": cfg.appearance,
              "noise": cfg.noise.to_dict(), "seed": cfg.seed, "seeding": "per demonstration",
              "n_grains": cfg.n_grains, "cup": cfg.cup,
              "bottle": cfg.bottle, "position_jitter_m": float(cfg.position_jitter_m),
              "placement": cfg.placement, "obstacles": list(cfg.obstacles),
              **({"fills": list(cfg.fills), "pour_amounts": list(cfg.pour_amounts)} if cfg.fills or cfg.pour_amounts else {}),
              "segmenter": ("TablePlaneSegmenter (depth only)" if cfg.segmenter == "plane"
                            else "LabelSegmenter (simulator segmentation)")}
    try:
        ds = write_raw_dataset(episodes(), output, repo_id, objects=dict(cfg.particles), camera=camera, source=source,
                               fps=fps, overwrite=overwrite, with_request=bool(cfg.fills or cfg.pour_amounts),
                               on_episode=(lambda k: bar.update(1)) if bar else None)
    finally:
        if bar:
            bar.close()
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
        else:
            env.close()
    stats["seconds"] = time.perf_counter() - t0
    return ds, stats
