"""Data subcommands of ``lerobot-particle``: collect, ingest, prepare, push-dataset."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def _collect(args) -> int:
    from .sim.collect import CollectConfig, collect_human_demos
    from .sim.tracker import TrackerNoise

    noise = TrackerNoise(depth_std_at_1m_m=args.depth_noise, drift_std_m=args.drift, lost_track_fraction=args.lost_tracks)
    cfg = CollectConfig(num_demos=args.demos, seed=args.seed, n_grains=args.grains, cup=args.cup, bottle=args.bottle,
                        configurations=args.configurations, noise=noise)
    ds, stats = collect_human_demos(args.output, cfg, repo_id=args.repo_id, overwrite=args.overwrite)
    rate = 60.0 * cfg.num_demos / max(stats["seconds"], 1e-9)
    print(f"Wrote {ds.meta.total_episodes} demonstrations ({ds.meta.total_frames} frames) to {args.output} "
          f"in {stats['seconds']:.1f} s ({rate:.1f} demos/min); demonstrator outcomes {stats['outcomes']}")
    return 0


def _ingest(args) -> int:

    from .data.camera import CameraModel
    from .data.phases import load_phase_file, segment_phases
    from .data.raw import RawEpisode, write_raw_dataset
    from .data.trackers import load_spatialtracker_uvd, load_tapip3d_npz

    camera = CameraModel.from_dict(json.loads(Path(args.camera).read_text()), args.camera)
    episodes, n_by_object = [], {}
    for demo_dir in args.demos:
        demo_dir = Path(demo_dir)
        tracks, valid = {}, {}
        for obj in args.objects:
            path = demo_dir / f"{obj}.npz"
            if args.format == "spatialtracker":
                tracks[obj], valid[obj] = load_spatialtracker_uvd(path, camera)
            else:
                out = load_tapip3d_npz(path, camera.T_world_cam)
                tracks[obj], valid[obj] = out["points"], out["valid"]
            n_by_object.setdefault(obj, tracks[obj].shape[1])
        lengths = {o: t.shape[0] for o, t in tracks.items()}
        if len(set(lengths.values())) != 1:
            from .data.errors import ParticleDataError

            raise ParticleDataError(f"{demo_dir}: objects have different numbers of frames {lengths}; track them over the same video")
        T = next(iter(lengths.values()))
        phase_file = next((p for p in (demo_dir / "phases.json", demo_dir / "phases.csv") if p.is_file()), None)
        phases = load_phase_file(phase_file, T) if phase_file else segment_phases(tracks[args.moving], valid[args.moving]).labels()
        episodes.append(RawEpisode(tracks=tracks, valid=valid, phases=phases, info={"source": str(demo_dir)}))
    ds = write_raw_dataset(episodes, args.output, args.repo_id, objects=n_by_object, camera=camera,
                           source={"kind": "tracker", "tracker": args.format, "inputs": [str(d) for d in args.demos]},
                           fps=args.fps, overwrite=args.overwrite)
    print(f"Ingested {ds.meta.total_episodes} demonstrations ({ds.meta.total_frames} frames) into {args.output}")
    return 0


def _prepare(args) -> int:
    from .data.prepare import prepare_dataset

    ds, report = prepare_dataset(args.raw, args.output, args.repo_id, N=args.points, T=args.timesteps,
                                 val_demos=args.val_demos, seed=args.seed, overwrite=args.overwrite)
    print(f"Prepared {report.samples} samples ({len(report.train_demos)} training / {len(report.val_demos)} "
          f"validation demonstrations) into {args.output}")
    print("Feature statistics of the training split (Table 4.1 analogue):")
    print(report.table)
    return 0


def _push(args) -> int:
    from .data.hub import push_particle_dataset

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
    p.add_argument("--depth-noise", type=float, default=0.002, help="depth noise std at 1 m (m)")
    p.add_argument("--drift", type=float, default=0.0005, help="tracker drift per frame (m)")
    p.add_argument("--lost-tracks", type=float, default=0.03, help="fraction of particles that slip off the object")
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

    p = sub.add_parser("prepare", help="raw particle dataset -> the training dataset of the particle policy")
    p.add_argument("--raw", required=True)
    p.add_argument("--output", required=True)
    p.add_argument("--repo-id", default="local/pour_prepared")
    p.add_argument("--points", type=int, default=25, help="N particles per object (thesis: 25)")
    p.add_argument("--timesteps", type=int, default=100, help="T timesteps per sample (thesis: 100)")
    p.add_argument("--val-demos", type=int, default=9, help="held-out demonstrations (thesis: 9)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--overwrite", action="store_true")
    p.set_defaults(func=_prepare)

    p = sub.add_parser("push-dataset", help="push a raw or prepared particle dataset to the hub")
    p.add_argument("root")
    p.add_argument("--repo-id", required=True)
    p.add_argument("--private", action="store_true")
    p.set_defaults(func=_push)
