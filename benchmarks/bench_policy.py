"""Training step time and planning latency of the particle policy, both sizes.

For the compact default (``configs/particle_cpu.json``) and the thesis model
(``configs/particle_thesis.json``, appendix A): one training step at batch 16 (median of 3
after a warm-up) and the full plan for M = 1, 20, 100 candidates (sampling + Mahalanobis
selection + rotation correction + poses + actions), printed beside the thesis' H100 plan
times (1.6 s, 3.4 s, 14.1 s; thesis 4.3.2).

The thesis model's plans cost minutes here (minutes per plan on a 2-core CPU), so by
default its M = 20 and M = 100 plans are *extrapolated*: one denoising step at batch M is
measured and multiplied by the number of DDIM steps, plus the measured planning overhead;
``--full-thesis`` measures them end to end instead. Every number printed is measured in
this run; the JSON (``--json``) records the commit and machine.

    python benchmarks/bench_policy.py [--sizes cpu,thesis] [--threads 1] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from compare_backbones import REPO, build_policy, ensure_dataset, stamp

THESIS_H100_S = {1: 1.6, 20: 3.4, 100: 14.1}


def load_sizes() -> dict:
    sizes = {}
    for name in ("cpu", "thesis"):
        fields = json.loads((REPO / "configs" / f"particle_{name}.json").read_text())["policy"]
        sizes[name] = {k: v for k, v in fields.items() if k != "type"}
    return sizes


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def bench_size(name: str, overrides: dict, root: Path, episodes, full: bool, ms) -> dict:
    policy = build_policy(overrides, root)
    cfg = policy.config
    n_params = sum(p.numel() for p in policy.parameters())
    idx = np.arange(16) % len(episodes.tasks)
    tracks = torch.as_tensor(episodes.tracks[idx], dtype=torch.float32)
    batch = {"action": tracks, cfg.moving_key: tracks[:, 0], cfg.target_key: torch.as_tensor(episodes.targets[idx], dtype=torch.float32),
             "task": [episodes.tasks[i] for i in idx]}
    optimizer = cfg.get_optimizer_preset().build(policy.get_optim_params())

    def train_step():
        loss, _ = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    policy.train()
    train_step()
    repeats = 3 if cfg.backbone == "unet1d" else 1
    step_s = median_time(train_step, repeats)
    print(f"[{name}] {n_params / 1e6:.1f} M params; train step (batch 16) {step_s:.3f} s", flush=True)

    policy.eval()
    i = episodes.tasks.index("pour")
    moving = torch.as_tensor(episodes.tracks[i, 0][None] + 0.5)
    target = torch.as_tensor(episodes.targets[i][None] + 0.5)
    plans = {}
    for M in ms:
        extrapolate = cfg.backbone == "unet2d" and not full and M > 1
        if not extrapolate:
            policy.plan(moving, target, ["pour"], num_candidates=M)  # warm-up
            t = median_time(lambda M=M: policy.plan(moving, target, ["pour"], num_candidates=M), 3 if step_s < 1 else 1)
            plans[M] = {"plan_s": t, "how": "measured"}
        else:
            x = torch.randn(M, 3, cfg.n_particles, cfg.horizon)
            cond = torch.zeros(M, cfg.condition_dim)
            k = torch.full((M,), 500, dtype=torch.long)
            with torch.no_grad():
                step = median_time(lambda x=x, k=k, cond=cond: policy.model.denoise(x, k, cond), 1)
            # Planning overhead = a 1-step plan minus one denoising step at batch M.
            saved = cfg.num_inference_steps
            cfg.num_inference_steps = 1
            one = median_time(lambda M=M: policy.plan(moving, target, ["pour"], num_candidates=M), 1)
            cfg.num_inference_steps = saved
            plans[M] = {"plan_s": saved * step + max(0.0, one - step), "how": f"extrapolated: {saved} x {step:.2f} s/step"}
        print(f"[{name}] plan M={M}: {plans[M]['plan_s']:.3f} s ({plans[M]['how']}); thesis H100 {THESIS_H100_S.get(M, float('nan'))} s",
              flush=True)
    return {"params": n_params, "train_step_s_batch16": step_s, "plans": plans, "sampler": cfg.noise_scheduler_type,
            "num_inference_steps": cfg.num_inference_steps, "backbone": cfg.backbone}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sizes", default="cpu,thesis")
    p.add_argument("--candidates", default="1,20,100", help="values of M")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--full-thesis", action="store_true", help="measure the thesis model's M > 1 plans end to end")
    p.add_argument("--data-root", default="/tmp/lerobot_particle_bench/synthetic_40_seed0")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    import lerobot_policy_particle  # noqa: F401
    from lerobot_particle.policy.validation import load_prepared_episodes

    root = ensure_dataset(Path(args.data_root), 40, 0)
    episodes = load_prepared_episodes(root)
    sizes = load_sizes()
    ms = [int(m) for m in args.candidates.split(",")]
    results = {"stamp": stamp(0), "thesis_h100_plan_s": THESIS_H100_S, "sizes": {}}
    for name in args.sizes.split(","):
        torch.manual_seed(0)
        results["sizes"][name] = bench_size(name, sizes[name], root, episodes, args.full_thesis, ms)
    s = results["stamp"]
    print(f"\nMachine: {s['machine']}, torch {s['torch']}, {args.threads} thread(s); commit {s['commit']}")
    print("| size | params (M) | train step b16 (s) | " + " | ".join(f"plan M={m} (s)" for m in ms) + " |")
    print("|---|---|---|" + "---|" * len(ms))
    for name, r in results["sizes"].items():
        print(f"| {name} ({r['backbone']}, {r['sampler']}-{r['num_inference_steps']}) | {r['params'] / 1e6:.1f} | "
              f"{r['train_step_s_batch16']:.3f} | " + " | ".join(
                  f"{r['plans'][m]['plan_s']:.3f}{'*' if r['plans'][m]['how'] != 'measured' else ''}" for m in ms) + " |")
    print("| thesis on H100 (thesis 4.3.2) | 35.0 | - | " + " | ".join(f"{THESIS_H100_S.get(m, float('nan'))}" for m in ms) + " |")
    print("(* extrapolated from one measured denoising step at batch M)")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2, default=float))
    return 0


if __name__ == "__main__":
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    sys.exit(main())
