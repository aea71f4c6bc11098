"""Data subcommands of ``lerobot-particle``: collect, ingest, ingest-rgbd, prepare, push-dataset."""

from __future__ import annotations

import argparse
import os
from pathlib import Path


def _collect(args) -> int:
    from ..data.quality import counts_table
    from ..data.raw import load_raw_meta
    from ..sim.collect import CollectConfig, collect_human_demos
    from ..sim.tracker import TrackerNoise

    noise = TrackerNoise(depth_std_at_1m_m=args.depth_noise, drift_std_m=args.drift, lost_track_fraction=args.lost_tracks)
    cfg = CollectConfig(num_demos=args.demos, seed=args.seed, n_grains=args.grains, cup=args.cup, bottle=args.bottle,
                        configurations=args.configurations, noise=noise, position_jitter_m=args.position_jitter,
                        placement=args.placement, obstacles=tuple(args.obstacles), tracker=args.tracker,
                        fills=tuple(args.fills), pour_amounts=tuple(args.pour_amounts), appearance=args.appearance,
                        segmenter=args.segmenter,
                        image_hw=tuple(args.image_size) if args.image_size else None)
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    ds, stats = collect_human_demos(args.output, cfg, repo_id=args.repo_id, overwrite=args.overwrite, workers=workers)
    rate = 60.0 * cfg.num_demos / max(stats["seconds"], 1e-9)
    print(f"Wrote {ds.meta.total_episodes} demonstrations ({ds.meta.total_frames} frames) to {args.output} "
          f"in {stats['seconds']:.1f} s ({rate:.1f} demos/min, {stats['workers']} worker process(es)); "
          f"demonstrator outcomes {stats['outcomes']}"
          + (f"; {stats['fault_retries']} demonstration(s) recorded again after a simulation fault" if stats.get("fault_retries") else ""))
    print(tracking_table(stats["tracking"], cfg.tracker))
    print("Invalid readings and tracks per phase (stored in meta/particle_raw.json):")
    print(counts_table(load_raw_meta(args.output).invalid or {}, INVALID_COLUMNS))
    return 0


def tracking_table(tracking: dict, tracker: str) -> str:
    """collect's tracking error against the simulator's truth, one line per object."""
    lines = [f"Tracking error of the {tracker} tracker against the simulator's truth (stored in meta/particle_raw.json):"]
    per_demo = tracking.get("tracker_s_per_demo")
    for name in ("bottle", "cup", "all"):
        row = tracking[name]
        if row["median_mm"] is None:
            lines.append(f"  {name:6s} no valid reading")
            continue
        lines.append(f"  {name:6s} median {row['median_mm']:5.1f} mm, p95 {row['p95_mm']:5.1f} mm, "
                     f"valid readings {100 * row['valid_share']:5.1f} % of {row['readings']}")
    if per_demo is not None:
        lines.append(f"  tracker time {per_demo:.2f} s per demonstration")
    return "\n".join(lines)


#: what ingest and collect print per phase and object (quality.reading_counts)
INVALID_COLUMNS = ("invalid_readings", "readings", "tracks_without_valid_reading", "tracks_with_invalid_readings", "tracks")


def _ingest(args) -> int:
    from ..data.ingest import ingest_demonstrations
    from ..data.quality import counts_table

    ds, report = ingest_demonstrations(args.demos, args.output, camera_file=args.camera, fmt=args.format,
                                       objects=args.objects, moving=args.moving, fps=args.fps, repo_id=args.repo_id,
                                       overwrite=args.overwrite)
    print(f"Ingested {ds.meta.total_episodes} demonstrations ({ds.meta.total_frames} frames) into {args.output}")
    print("Invalid readings and tracks per phase (stored in meta/particle_raw.json):")
    print(counts_table(report.invalid, INVALID_COLUMNS))
    return 0


def _ingest_rgbd(args) -> int:
    from ..data.ingest_rgbd import ingest_rgbd, tracking_lines
    from ..data.quality import counts_table

    ds, report = ingest_rgbd(args.recordings, args.output, objects=args.objects, particles=args.particles,
                             moving=args.moving, depth_scale=args.depth_scale, masks=args.masks, fps=args.fps,
                             repo_id=args.repo_id, overwrite=args.overwrite, seed=args.seed,
                             yolo_weights=args.yolo_weights, sam_weights=args.sam_weights)
    print(f"Ingested {ds.meta.total_episodes} recordings ({ds.meta.total_frames} frames at {ds.meta.fps} fps) into "
          f"{args.output}; tracked by the pixel tracker:")
    print("\n".join(tracking_lines(report.tracking)))
    print("Invalid readings and tracks per phase (stored in meta/particle_raw.json):")
    print(counts_table(report.invalid, INVALID_COLUMNS))
    return 0


def _prepare(args) -> int:
    from ..data.prepare import prepare_dataset
    from ..data.quality import counts_table

    ds, report = prepare_dataset(args.raw, args.output, args.repo_id, N=args.points, T=args.timesteps,
                                 val_demos=args.val_demos, seed=args.seed, overwrite=args.overwrite,
                                 cup_centre=args.cup_centre, strict=args.strict)
    from ..data.prepared import FORMAT_VERSION

    print(f"Prepared {report.samples} samples ({len(report.train_demos)} training / {len(report.val_demos)} "
          f"validation demonstrations) into {args.output} (prepared format {FORMAT_VERSION}: each track stored flat, "
          f"T x N x 3 = {args.timesteps} x {args.points} x 3 values)")
    if report.skipped:
        by_phase = {}
        for s in report.skipped:
            by_phase.setdefault(s["phase"], []).append(s["episode"])
        print(f"Left out {len(report.skipped)} phase(s) whose object the tracker lost (meta/particle.json, "
              f"source.skipped_phases): " + "; ".join(f"{p} of episodes {e}" for p, e in by_phase.items()))
    if report.cleaning:
        print("Tracks kept and dropped by cleaning, per phase (stored in meta/particle.json):")
        print(counts_table(report.cleaning, ("kept", "tracks", "filled_readings", "invalid_depth", "median_outlier",
                                             "far_from_mean")))
    print("Feature statistics of the training split (Table 4.1 analogue):")
    print(report.table)
    return 0


def _push(args) -> int:
    from ..data.dataset_files import check_lerobot_dataset_files
    from ..data.hub import dataset_kind, push_particle_dataset
    from ..errors import check_repo_id

    check_repo_id(args.repo_id)
    check_lerobot_dataset_files(args.root, kind=dataset_kind(args.root) if Path(args.root).is_dir() else None)
    kind = push_particle_dataset(args.root, args.repo_id, private=args.private)
    print(f"Pushed the {kind} particle dataset at {args.root} to {args.repo_id}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("collect", help="record human demonstrations in gym_pour/PourHuman-v0 as a raw particle dataset")
    p.add_argument("--output", required=True, help="dataset folder to create")
    p.add_argument("--repo-id", default="local/pour_human_raw")
    p.add_argument("--demos", type=int, default=50, help="number of demonstrations (thesis: 50)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--grains", type=int, default=60)
    p.add_argument("--cup", default="original")
    p.add_argument("--bottle", default="original")
    p.add_argument("--configurations", nargs="*", default=None, help="grid configurations like A1->C1 (default: all 24)")
    p.add_argument("--position-jitter", type=float, default=0.003, metavar="METRES",
                   help="objects uniformly within this many metres (per axis) of their grid points (0.003; up to 0.10: "
                        "continuous placements, anywhere between the grid points)")
    p.add_argument("--placement", choices=["grid", "table"], default="grid",
                   help="grid: the configurations' grid points (default); table: both objects anywhere on about "
                        "60 x 40 cm of the table, 15-45 cm apart, never in the held-out far left corner (gym_pour/placement.py)")
    p.add_argument("--obstacles", nargs="*", default=[], choices=["none", "box", "bottle", "shelf"],
                   help="what stands in the way: one of these drawn per demonstration ('none': nothing; gym_pour/obstacles.py); "
                        "the human detours round it (default: nothing in the way)")
    p.add_argument("--fills", nargs="*", type=float, default=[], metavar="SHARE",
                   help="the bottle's fill level (share of its grain capacity, 0.2..1, instead of --grains): one of these "
                        "drawn per demonstration; with --fills or --pour-amounts the dataset carries each demonstration's "
                        "request (observation.pour_request) and a policy trained on it is conditioned on it")
    p.add_argument("--pour-amounts", nargs="*", type=float, default=[], metavar="SHARE",
                   help="the share of the bottle's content the human pours (0.1..1; 1: all of it): one drawn per demonstration")
    p.add_argument("--tracker", choices=["pixel", "simulated"], default="pixel",
                   help="pixel: the OpenCV tracker on the rendered RGB-D frames (data/pixel_tracker.py); simulated: "
                        "the true poses plus a noise model (sim/tracker.py)")
    p.add_argument("--appearance", default="default",
                   help="gym_pour scene look: default (printed bottle and cup), plain (solid-coloured objects), ...")
    p.add_argument("--segmenter", choices=["buffer", "plane"], default="buffer",
                   help="first-frame masks: the simulator's segmentation buffer (standing in for a detector + SAM) or "
                        "the table's plane from depth, then connected components (reads no buffer)")
    p.add_argument("--image-size", type=int, nargs=2, default=None, metavar=("HEIGHT", "WIDTH"),
                   help="rendered frames in pixels (default: 240 320 for the pixel tracker, 120 160 for the simulated)")
    p.add_argument("--depth-noise", type=float, default=0.002, help="depth noise std at 1 m (m)")
    p.add_argument("--drift", type=float, default=0.0005, help="tracker drift per frame (m)")
    p.add_argument("--lost-tracks", type=float, default=0.03, help="fraction of particles that slip off the object")
    p.add_argument("--workers", type=int, default=None,
                   help="processes that record demonstrations (default: one per CPU; 1: this process). The dataset is "
                        "the same for any number: each demonstration has its own seeds")
    p.add_argument("--overwrite", action="store_true")
    p.set_defaults(func=_collect)

    p = sub.add_parser("ingest", help="turn real tracker output into a raw particle dataset")
    p.add_argument("demos", nargs="+", help="one folder per demonstration with <object>.npz (+ optional phases.json/csv)")
    p.add_argument("--format", choices=["spatialtracker", "tapip3d"], required=True)
    p.add_argument("--camera", required=True, help="JSON with K, dist, T_world_cam, width, height")
    p.add_argument("--objects", nargs="+", default=["bottle", "cup"])
    p.add_argument("--moving", default="bottle", help="object whose motion segments the phases")
    p.add_argument("--fps", type=int, default=30)
    p.add_argument("--output", required=True)
    p.add_argument("--repo-id", default="local/pour_tracked_raw")
    p.add_argument("--overwrite", action="store_true")
    p.set_defaults(func=_ingest)

    p = sub.add_parser("ingest-rgbd", help="track RGB-D recordings (TUM RGB-D layout) into a raw particle dataset")
    p.add_argument("recordings", nargs="+", metavar="REC_DIR",
                   help="one folder per recording: rgb.txt, depth.txt, rgb/, depth/, camera.json, masks/<object>.png "
                        "(+ optional phases.json/csv)")
    p.add_argument("--output", required=True)
    p.add_argument("--objects", nargs="+", default=["bottle", "cup"])
    p.add_argument("--particles", type=int, nargs="+", default=None, metavar="N",
                   help="particles per object: one N for all, or one per object (default: bottle 160, cup 120)")
    p.add_argument("--depth-scale", type=float, default=5000.0,
                   help="depth PNG units per metre (TUM: 5000; RealSense / Azure Kinect exports in mm: 1000)")
    p.add_argument("--masks", choices=["png", "sam"], default="png",
                   help="first-frame masks: masks/<object>.png, or YOLO-World + SAM (the perception extra)")
    p.add_argument("--yolo-weights", default=None, help="--masks sam: YOLO-World weights "
                   "(default ~/.cache/lerobot_particle/perception/yolov8s-worldv2.pt)")
    p.add_argument("--sam-weights", default=None, help="--masks sam: SAM weights "
                   "(default ~/.cache/lerobot_particle/perception/sam_b.pt)")
    p.add_argument("--moving", default="bottle", help="object whose motion segments the phases")
    p.add_argument("--fps", type=int, default=None, help="frame rate (default: from the timestamps)")
    p.add_argument("--seed", type=int, default=0, help="the tracker's RANSAC seed")
    p.add_argument("--repo-id", default="local/pour_rgbd_raw")
    p.add_argument("--overwrite", action="store_true")
    p.set_defaults(func=_ingest_rgbd)

    p = sub.add_parser("prepare", help="raw particle dataset -> the training dataset of the particle policy")
    p.add_argument("--raw", required=True)
    p.add_argument("--output", required=True)
    p.add_argument("--repo-id", default="local/pour_prepared")
    p.add_argument("--points", type=int, default=25, help="N particles per object (thesis: 25)")
    p.add_argument("--timesteps", type=int, default=100, help="T timesteps per sample (thesis: 100)")
    p.add_argument("--val-demos", type=int, default=9, help="held-out demonstrations (thesis: 9)")
    p.add_argument("--cup-centre", default="mean", metavar="mean|axis",
                   help="the cup frame's origin: the cup cloud's mean (thesis 4.3.1) or its symmetry axis (circle fit; "
                        "the camera sees only the cup's near half, so the mean lies off the axis)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--strict", action="store_true",
                   help="a phase whose object the tracker lost is an error (default: left out and listed)")
    p.add_argument("--overwrite", action="store_true")
    p.set_defaults(func=_prepare)

    p = sub.add_parser("push-dataset", help="push a raw or prepared particle dataset to the hub")
    p.add_argument("root")
    p.add_argument("--repo-id", required=True)
    p.add_argument("--private", action="store_true")
    p.set_defaults(func=_push)
