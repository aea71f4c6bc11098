"""Tracking error against the simulator's truth: the pixel tracker on the printed objects, on the
plain objects, and the simulated tracker's noise model, on the same demonstrations (issue 31);
and the pixel tracker seeded in masks that the table-plane segmenter finds without a segmentation
buffer, with those masks' overlap with the buffer's.

Runs the real ``lerobot-particle collect`` once per setting on the first ``--demos``
demonstrations of ``--seed`` (demonstration i depends on (seed, i) only, so these are the main
job's first demonstrations) and reads what collect measured (``meta/particle_raw.json``,
``source.tracking``: per object the median and 95th-percentile error of the valid readings of the
particles seeded in the first frame, their share of valid readings, the tracker's time per
demonstration). With ``--main-job RUN``, the main job's own collection (all its demonstrations)
is added as a row.

    MUJOCO_GL=egl python benchmarks/tracking_error.py --demos 20 --main-job runs/main \
        --json docs/results/tracking_error.json --markdown docs/results/tracking_error.md
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: (label, collect flags)
SETTINGS = (
    ("pixel tracker, printed objects (default)", ["--tracker", "pixel", "--appearance", "default"]),
    ("pixel tracker, plain objects", ["--tracker", "pixel", "--appearance", "plain"]),
    ("simulated tracker (noise model)", ["--tracker", "simulated", "--appearance", "default"]),
    ("pixel tracker, printed objects, table-plane masks (no segmentation buffer)",
     ["--tracker", "pixel", "--appearance", "default", "--segmenter", "plane"]),
)


def plane_mask_iou(demos: int, seed: int) -> dict:
    """Per object, the intersection over union of the table-plane segmenter's first-frame masks with
    the segmentation buffer's, over the first ``demos`` demonstrations of ``seed`` (median, minimum)."""
    import gymnasium as gym
    import numpy as np

    import gym_pour
    from gym_pour.perception import noisy_depth
    from lerobot_particle.data.plane_segmenter import TablePlaneSegmenter
    from lerobot_particle.sim.collect import DEFAULT_IMAGE_HW, OBJECTS, camera_model, demo_env_seed, demo_rng

    env = gym.make("gym_pour/PourHuman-v0", image_size=DEFAULT_IMAGE_HW["pixel"], obs_every=0)
    names = gym_pour.configuration_names()
    iou = {name: [] for name in OBJECTS}
    for i in range(demos):
        rng = demo_rng(seed, i)
        env.reset(seed=demo_env_seed(seed, i), options={"configuration": names[int(rng.integers(len(names)))]})
        rgb, depth, labels = env.unwrapped.render_views()
        masks = TablePlaneSegmenter(camera_model(env), objects=OBJECTS).segment(rgb, noisy_depth(depth, rng, 0.002, 0.002))
        for name in OBJECTS:
            truth = labels == gym_pour.scene.LABELS[name]
            iou[name].append(float((masks[name] & truth).sum() / max((masks[name] | truth).sum(), 1)))
    env.close()
    return {name: {"median": float(np.median(v)), "min": float(np.min(v)), "frames": len(v)} for name, v in iou.items()}


def _row(label: str, tracking: dict, demos: int, seconds: float | None) -> dict:
    return {"setting": label, "demos": demos, "collect_s": seconds, **{k: tracking[k] for k in ("bottle", "cup", "all")},
            "tracker_s_per_demo": tracking.get("tracker_s_per_demo")}


def markdown(rows: list[dict], meta: dict) -> str:
    lines = [f"Tracking error against the simulator's truth (`benchmarks/tracking_error.py`, seed {meta['seed']}, "
             f"commit `{meta['commit']}`, {meta['machine']}).", "",
             "| setting | demos | bottle median / p95 (mm) | bottle valid | cup median / p95 (mm) | cup valid "
             "| tracker s / demo |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        b, c = r["bottle"], r["cup"]
        t = "–" if r["tracker_s_per_demo"] is None else f"{r['tracker_s_per_demo']:.2f}"
        lines.append(f"| {r['setting']} | {r['demos']} | {b['median_mm']:.1f} / {b['p95_mm']:.1f} | "
                     f"{100 * b['valid_share']:.0f} % | {c['median_mm']:.1f} / {c['p95_mm']:.1f} | "
                     f"{100 * c['valid_share']:.0f} % | {t} |")
    lines += ["", "Valid share: of the readings of the particles seeded in the first frame (occluded, turned-away "
              "and lost ones are invalid). The truth of a particle: its seed pixel lifted with the true first-frame "
              "depth, moved by the object's true motion."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    from lerobot_particle.evaluation.commands import executable
    from lerobot_particle.provenance import provenance

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--demos", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--main-job", default=None, help="a main-job run folder: its raw dataset's tracking as a row")
    p.add_argument("--json", default=None)
    p.add_argument("--markdown", default=None)
    args = p.parse_args(argv)
    rows = []
    if args.main_job:
        raw_meta = json.loads((Path(args.main_job) / "raw" / "meta" / "particle_raw.json").read_text())
        pipeline = json.loads((Path(args.main_job) / "pipeline.json").read_text())
        demos = pipeline["config"]["demos"]
        rows.append(_row(f"main job's collection ({raw_meta['source']['tracker']})", raw_meta["source"]["tracking"],
                         demos, pipeline["wall_times_s"].get("collect_s")))
    with tempfile.TemporaryDirectory() as tmp:
        for i, (label, flags) in enumerate(SETTINGS):
            out = Path(tmp) / f"raw{i}"
            t0 = time.perf_counter()
            subprocess.run([executable("lerobot-particle"), "collect", "--output", str(out), "--demos", str(args.demos),
                            "--seed", str(args.seed), f"--workers={args.workers}", *flags], check=True,
                           stdout=subprocess.DEVNULL)
            seconds = time.perf_counter() - t0
            tracking = json.loads((out / "meta" / "particle_raw.json").read_text())["source"]["tracking"]
            rows.append(_row(label, tracking, args.demos, seconds))
            print(f"{label}: bottle {tracking['bottle']['median_mm']:.1f} / {tracking['bottle']['p95_mm']:.1f} mm, "
                  f"cup {tracking['cup']['median_mm']:.1f} / {tracking['cup']['p95_mm']:.1f} mm", file=sys.stderr)
    meta = {**provenance(args.seed), "demos": args.demos}
    iou = plane_mask_iou(args.demos, args.seed)
    text = markdown(rows, meta) + ("\nTable-plane masks against the segmentation buffer's, first frames (IoU, median / "
                                   "lowest): " + ", ".join(f"{k} {v['median']:.2f} / {v['min']:.2f}" for k, v in iou.items())
                                   + "\n")
    print(text)
    if args.json:
        Path(args.json).write_text(json.dumps({"meta": meta, "rows": rows, "plane_mask_iou": iou}, indent=2) + "\n")
    if args.markdown:
        Path(args.markdown).write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
