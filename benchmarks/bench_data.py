"""Collection rate (human demonstrations per minute in PourHuman-v0, simulated tracker
included) and ingestion throughput (tracker .npz -> raw LeRobotDataset, frames per second).

    .venv/bin/python benchmarks/bench_data.py [--demos 5] [--ingest-demos 4] [--json docs/results/bench_data.json]

Issue-4 target: 50 demonstrations in <= 10 minutes on a 2-core CPU.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from lerobot_particle.provenance import provenance


def bench_collect(n: int, seed: int, tmp: Path) -> dict:
    from lerobot_particle.sim.collect import CollectConfig, collect_human_demos

    t0 = time.perf_counter()
    ds, stats = collect_human_demos(tmp / "raw", CollectConfig(num_demos=n, seed=seed), progress=False)
    wall = time.perf_counter() - t0
    return {"demos": n, "frames": int(ds.meta.total_frames), "seconds": wall, "demos_per_min": 60.0 * n / wall,
            "projected_50_demos_min": 50 * wall / n / 60.0, "outcomes": stats["outcomes"]}


def bench_ingest(n: int, seed: int, tmp: Path, T: int = 300, N: int = 400) -> dict:
    from lerobot_particle.data.camera import CameraModel
    from lerobot_particle.data.phases import segment_phases
    from lerobot_particle.data.raw import RawEpisode, write_raw_dataset
    from lerobot_particle.data.trackers import load_tapip3d_npz
    from lerobot_particle.geometry import cylinder_surface_points, pour_track

    rng = np.random.default_rng(seed)
    camera = CameraModel(K=[[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]], dist=[0.1, -0.2, 0, 0, 0.05],
                         T_world_cam=np.eye(4), width=640, height=480)
    for i in range(n):  # tracker files: a pour 0.6-0.9 m in front of the camera (camera frame = world here)
        bottle = cylinder_surface_points(N, rng, radius_m=0.035, height_m=0.2, base=(0.3, 0.0, 0.0))
        track = pour_track(bottle, np.zeros(3), T=T) @ np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]).T + [0, 0, 0.8]
        cup = np.repeat(cylinder_surface_points(N, rng, radius_m=0.05, height_m=0.09)[None] + [0, 0, 0.8], T, 0)
        for name, pts in (("bottle", track), ("cup", cup)):
            (tmp / f"demo{i}").mkdir(exist_ok=True)
            np.savez(tmp / f"demo{i}" / f"{name}.npz", coords=pts, visibs=np.ones(pts.shape[:2], np.float32),
                     intrinsics=np.repeat(camera.K[None], T, 0), extrinsics=np.repeat(np.eye(4)[None], T, 0))
    t0 = time.perf_counter()
    episodes = []
    for i in range(n):
        loaded = {o: load_tapip3d_npz(tmp / f"demo{i}" / f"{o}.npz", camera.T_world_cam) for o in ("bottle", "cup")}
        try:
            phases = segment_phases(loaded["bottle"]["points"], loaded["bottle"]["valid"]).labels()
        except ValueError:
            phases = ["pick"] * (T // 3) + ["pour"] * (T // 3) + ["place"] * (T - 2 * (T // 3))
        episodes.append(RawEpisode(tracks={o: v["points"] for o, v in loaded.items()},
                                   valid={o: v["valid"] for o, v in loaded.items()}, phases=phases))
    t_load = time.perf_counter() - t0
    write_raw_dataset(episodes, tmp / "ingested", "local/bench", objects={"bottle": N, "cup": N}, camera=camera,
                      source={"kind": "benchmark"}, fps=30)
    wall = time.perf_counter() - t0
    return {"demos": n, "frames": n * T, "particles_per_object": N, "load_and_segment_s": t_load, "seconds": wall,
            "frames_per_s": n * T / wall}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demos", type=int, default=5)
    parser.add_argument("--ingest-demos", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        result = {"collect": bench_collect(args.demos, args.seed, Path(tmp)),
                  "ingest": bench_ingest(args.ingest_demos, args.seed, Path(tmp))}
    result["meta"] = provenance(args.seed)
    c, i = result["collect"], result["ingest"]
    print(f"collect: {c['demos']} demos in {c['seconds']:.1f} s = {c['demos_per_min']:.1f} demos/min "
          f"(50 demos ≈ {c['projected_50_demos_min']:.1f} min; target <= 10)")
    print(f"ingest:  {i['frames']} frames x 2 objects x {i['particles_per_object']} particles in {i['seconds']:.1f} s "
          f"= {i['frames_per_s']:.0f} frames/s")
    print(f"({result['meta']['machine']}, commit {result['meta']['commit']})")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
