"""What one training step of the visual baseline costs on this machine, per configuration.

Each variant is a shipped preset (``configs/diffusion_baseline*.json``) with a few policy
fields changed; it is trained for ``--steps`` steps by the real ``lerobot-train`` CLI on a
``record-robot-demos`` dataset, and the step time is LeRobot's own log of the last
``--log-freq`` steps (``updt_s``: forward + backward + optimiser; ``data_s``: waiting for the
batch). From it: samples per second and the epochs of the dataset that 60 minutes buy, the
budget of issue 16. Results go to ``--json`` with the machine, commit and load average.

    MUJOCO_GL=egl HF_HUB_OFFLINE=1 .venv/bin/python benchmarks/bench_baseline_train.py \\
        --dataset runs/baseline/demos --json docs/results/bench_baseline_train.json

Run it on an otherwise idle machine: each variant uses one torch thread, plus one loader
process where ``num_workers`` is 1.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from lerobot_particle.provenance import provenance

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "lerobot_particle" / "configs"
SIDE = {"observation.images.side": {"type": "VISUAL", "shape": [3, 96, 96]}}
#: variant -> (preset, policy fields changed, batch size or None (the preset's), DataLoader workers)
VARIANTS = {
    "cpu": ("diffusion_baseline", {}, None, 1),
    "cpu_no_loader": ("diffusion_baseline", {}, None, 0),
    "cpu_96px": ("diffusion_baseline", {"resize_shape": None, "crop_shape": [86, 86]}, None, 1),
    "cpu_two_cameras": ("diffusion_baseline", {"input_features": "+side"}, None, 1),
    "cpu_8_observations": ("diffusion_baseline", {"n_obs_steps": 8, "drop_n_last_frames": 1}, None, 1),
    # the preset this one replaced: 8 observations x 2 cameras at 64 px, batch 8
    "previous": ("diffusion_baseline_thesis", {"resize_shape": [64, 64], "down_dims": [64, 128, 256],
                                               "optimizer_lr": 3e-4}, 8, 0),
    "thesis": ("diffusion_baseline_thesis", {}, None, 1),
}
LOG_LINE = re.compile(r"step:(\S+) .*?updt_s:([0-9.]+) data_s:([0-9.]+)")


def variant_config(name: str, out: Path) -> tuple[Path, int, int]:
    """The variant's config file in ``out``; returns (path, batch size, loader workers)."""
    preset, fields, batch, loaders = VARIANTS[name]
    config = json.loads((CONFIGS / f"{preset}.json").read_text())
    for key, value in fields.items():
        if value == "+side":
            value = {**config["policy"]["input_features"], **SIDE}
        config["policy"][key] = value
    if batch is not None:
        config["batch_size"] = batch
    path = out / f"{name}.json"
    path.write_text(json.dumps(config, indent=2))
    return path, config["batch_size"], loaders


def time_variant(name: str, dataset: Path, steps: int, log_freq: int, out: Path) -> dict:
    config, batch, loaders = variant_config(name, out)
    exe = str(Path(sys.executable).with_name("lerobot-train"))
    cmd = [exe, f"--config_path={config}", "--dataset.repo_id=local/pour_franka_visual", f"--dataset.root={dataset}",
           "--dataset.video_backend=pyav", "--policy.device=cpu", f"--num_workers={loaders}",
           "--policy.push_to_hub=false", f"--steps={steps}", f"--log_freq={log_freq}", f"--save_freq={10 * steps}",
           "--seed=0", f"--output_dir={out / name}", f"--job_name=bench_{name}"]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{name}: lerobot-train failed:\n{proc.stderr[-3000:]}")
    lines = LOG_LINE.findall(proc.stdout + proc.stderr)
    if not lines:
        raise RuntimeError(f"{name}: no step log line in lerobot-train's output")
    _, updt, data = lines[-1]
    step_s = float(updt) + float(data)
    frames = json.loads((dataset / "meta" / "info.json").read_text())["total_frames"]
    return {"preset": VARIANTS[name][0], "changed": VARIANTS[name][1], "batch_size": batch, "num_workers": loaders,
            "steps": steps, "update_s": float(updt), "data_s": float(data), "step_s": step_s,
            "samples_per_s": batch / step_s, "epochs_in_60_min": 3600 * batch / step_s / frames, "wall_s": wall}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", required=True, help="a record-robot-demos dataset (--observation images)")
    parser.add_argument("--variants", nargs="+", default=[v for v in VARIANTS if v != "thesis"], choices=list(VARIANTS),
                        help="default: all but 'thesis' (tens of seconds per step on a CPU: time it with --steps 4 "
                             "--log-freq 2)")
    parser.add_argument("--steps", type=int, default=40, help="training steps per variant")
    parser.add_argument("--log-freq", type=int, default=20, help="the step time is the mean of the last this many")
    parser.add_argument("--json", default=None, help="write the result here")
    args = parser.parse_args()
    if args.steps < 2 * args.log_freq or args.log_freq < 1:
        parser.error("--steps must be at least twice --log-freq (the first log window includes the warm-up)")
    dataset = Path(args.dataset)
    if not (dataset / "meta" / "info.json").is_file():
        parser.error(f"{dataset}: not a LeRobotDataset (no meta/info.json); record one with "
                     f"`lerobot-particle record-robot-demos --output {dataset}`")
    load_before = os.getloadavg()
    results = {}
    with tempfile.TemporaryDirectory(prefix="bench_baseline_train_") as tmp:
        for name in args.variants:
            results[name] = time_variant(name, dataset, args.steps, args.log_freq, Path(tmp))
            r = results[name]
            print(f"{name:20s} {r['step_s']:.2f} s/step (update {r['update_s']:.2f}, data {r['data_s']:.2f}), "
                  f"batch {r['batch_size']}, {r['samples_per_s']:.1f} samples/s, "
                  f"{r['epochs_in_60_min']:.1f} epochs in 60 min", flush=True)
    out = {"meta": {**provenance(), "dataset": str(dataset), "load_before": load_before, "load_after": os.getloadavg()},
           "variants": results}
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
