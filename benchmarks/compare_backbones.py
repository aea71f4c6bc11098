"""Choose the compact default backbone by measurement.

Every candidate is trained for the same wall-clock budget on the same synthetic prepared
dataset (``lerobot_particle.data.synthetic_dataset``), through the policy's own training
step (``ParticleDiffusionPolicy.forward``: augmentation, normalisation, eq. 4.5 loss) with
the config's Adam preset and a cosine schedule with warm-up, batch 16; then evaluated on
the validation split (Table 5.1 / 5.2 rows: single sample vs M = 20 with Mahalanobis
selection) and timed for a full M = 20 plan (sampling + selection + correction + poses).

Runs are split so each stays under ten minutes on a 2-core CPU::

    python benchmarks/compare_backbones.py run --candidates unet1d_32_x0 --budget-s 150   # one per run
    python benchmarks/compare_backbones.py run --candidates thesis --budget-s 150 --eval-candidates 1
    python benchmarks/compare_backbones.py samplers --candidate unet1d_32_x0
    python benchmarks/compare_backbones.py report      # -> docs/results/backbones.{json,md}

Nothing in the report is typed by hand: every number comes from the JSON the runs write
(``$BACKBONE_RESULTS``, default ``/tmp/lerobot_particle_bench/results``), stamped with the
commit, the seed and the machine; ``report`` merges them into ``docs/results/backbones.json``.
The choice rule is fixed in code: among candidates whose M = 20 plan meets the 1 s target,
the lowest mean endpoint error after Mahalanobis selection.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
RESULTS = Path(os.environ.get("BACKBONE_RESULTS", "/tmp/lerobot_particle_bench/results"))  # per-run JSON
PLAN_TARGET_S = 1.0  # a full M = 20 plan within 1 s on a 2-core CPU keeps a plan cheaper than one env second
DOC = REPO / "docs" / "results" / "backbones.md"

UNET2D_SMALL = dict(backbone="unet2d", block_out_channels=(32, 64, 64), layers_per_block=1, norm_num_groups=16,
                    down_block_types=("DownBlock2D", "CrossAttnDownBlock2D", "CrossAttnDownBlock2D"),
                    up_block_types=("CrossAttnUpBlock2D", "CrossAttnUpBlock2D", "UpBlock2D"),
                    num_inference_steps=10, timestep_spacing="trailing")
#: name -> ParticleDiffusionConfig overrides.
_1D = dict(backbone="unet1d", num_inference_steps=10, timestep_spacing="trailing")
CANDIDATES = {
    "unet1d_32_eps": dict(_1D, unet1d_down_dims=(32, 64, 128), prediction_type="epsilon"),
    "unet1d_32_x0": dict(_1D, unet1d_down_dims=(32, 64, 128), prediction_type="sample"),
    "unet1d_64_x0": dict(_1D, unet1d_down_dims=(64, 128, 256), prediction_type="sample"),
    "unet1d_32_x0_cosine": dict(_1D, unet1d_down_dims=(32, 64, 128), prediction_type="sample", beta_schedule="squaredcos_cap_v2"),
    "unet1d_32_x0_lr1e-3": dict(_1D, unet1d_down_dims=(32, 64, 128), prediction_type="sample", optimizer_lr=1e-3),
    "unet2d_small": UNET2D_SMALL,
    "thesis": json.loads((REPO / "configs" / "particle_thesis.json").read_text())["policy"],
}
SAMPLERS = {
    "DDIM-5": dict(noise_scheduler_type="DDIM", num_inference_steps=5),
    "DDIM-10": dict(noise_scheduler_type="DDIM", num_inference_steps=10),
    "DDIM-20": dict(noise_scheduler_type="DDIM", num_inference_steps=20),
    "DPM++-5": dict(noise_scheduler_type="DPMSolver", num_inference_steps=5),
    "DPM++-10": dict(noise_scheduler_type="DPMSolver", num_inference_steps=10),
}


def stamp(seed: int) -> dict:
    def git(*args):
        try:
            return subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True, check=True).stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            return "unknown"

    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"commit": git("rev-parse", "--short", "HEAD"), "dirty": bool(git("status", "--porcelain", "--untracked-files=no")),
            "seed": seed, "machine": f"{platform.machine()}, {cpu}, {os.cpu_count()} cores",
            "torch": torch.__version__, "torch_threads": torch.get_num_threads(),
            "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


def ensure_dataset(root: Path, n_demos: int, seed: int) -> Path:
    from lerobot_particle.data.synthetic_dataset import make_synthetic_prepared_dataset

    if not (root / "meta" / "particle.json").exists():
        make_synthetic_prepared_dataset(root, n_demos=n_demos, seed=seed)
    return root


def make_config(overrides: dict):
    from lerobot.configs.types import FeatureType, PolicyFeature

    from lerobot_particle.policy import ParticleDiffusionConfig

    kw = {k: (tuple(v) if isinstance(v, list) else v) for k, v in overrides.items() if k != "type"}
    cfg = ParticleDiffusionConfig(device="cpu", push_to_hub=False, **kw)
    feats = {cfg.moving_key: PolicyFeature(FeatureType.STATE, (cfg.n_particles, 3)),
             cfg.target_key: PolicyFeature(FeatureType.STATE, (cfg.n_particles, 3))}
    cfg.input_features = feats
    cfg.output_features = {"action": PolicyFeature(FeatureType.ACTION, (cfg.n_particles, 3))}
    return cfg


def build_policy(overrides: dict, root: Path):
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_policy

    cfg = make_config(overrides)
    cfg.input_features, cfg.output_features = {}, {}
    return make_policy(cfg, ds_meta=LeRobotDatasetMetadata("local/bench", root=root))


def train_for(policy, episodes, train_idx, budget_s: float, batch_size: int, seed: int) -> dict:
    """Train with the policy's own loss for ``budget_s`` seconds of this process's CPU time.

    With one torch thread, CPU time is the wall clock of a dedicated core; it does not
    shrink when other jobs share the machine, so every candidate gets the same compute."""
    cfg = policy.config
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    tracks = torch.as_tensor(episodes.tracks, dtype=torch.float32)
    targets = torch.as_tensor(episodes.targets, dtype=torch.float32)
    optimizer = cfg.get_optimizer_preset().build(policy.get_optim_params())

    def batch():
        idx = rng.choice(train_idx, size=batch_size, replace=len(train_idx) < batch_size)
        return {"action": tracks[idx], cfg.moving_key: tracks[idx, 0], cfg.target_key: targets[idx],
                "task": [episodes.tasks[i] for i in idx]}

    def step():
        loss, _ = policy.forward(batch())
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), 10.0)
        optimizer.step()
        return float(loss.detach())

    policy.train()
    t0, w0 = time.process_time(), time.perf_counter()
    for _ in range(2):
        step()
    per_step = (time.process_time() - t0) / 2
    total = max(3, int(budget_s / per_step))
    from diffusers.optimization import get_scheduler

    scheduler = get_scheduler(cfg.scheduler_name, optimizer, num_warmup_steps=min(cfg.scheduler_warmup_steps, max(1, total // 10)),
                              num_training_steps=total)
    losses, steps = [], 2
    while time.process_time() - t0 < budget_s:
        losses.append(step())
        scheduler.step()
        steps += 1
    cpu = time.process_time() - t0
    tail = losses[-max(1, len(losses) // 10):] or [math.nan]
    return {"steps": steps, "train_cpu_s": cpu, "train_wall_s": time.perf_counter() - w0, "step_s": cpu / steps,
            "final_loss": float(np.mean(tail))}


def time_plan(policy, episodes, index: int, M: int, repeats: int = 3) -> float:
    cfg = policy.config
    moving = torch.as_tensor(episodes.tracks[index, 0][None] + 0.5)  # a world frame: the cup at (0.5, 0.5, 0.5)
    target = torch.as_tensor(episodes.targets[index][None] + 0.5)
    times = []
    for r in range(repeats):
        gen = torch.Generator().manual_seed(r)
        t0 = time.perf_counter()
        policy.plan(moving, target, [episodes.tasks[index]], num_candidates=M, generator=gen)
        times.append(time.perf_counter() - t0)
    del cfg
    return statistics.median(times)


def cmd_run(args) -> int:
    from lerobot_particle.policy.validation import evaluate_policy, json_ready, load_prepared_episodes

    root = ensure_dataset(Path(args.data_root), args.demos, args.seed)
    episodes = load_prepared_episodes(root)
    train_idx = episodes.split("train")
    val_idx = [i for i in episodes.split("validation") if args.eval_actions == "all" or episodes.tasks[i] in args.eval_actions.split(",")]
    RESULTS.mkdir(parents=True, exist_ok=True)
    for name in args.candidates.split(","):
        overrides = CANDIDATES[name]
        policy = build_policy(overrides, root)
        n_params = sum(p.numel() for p in policy.parameters())
        print(f"[{name}] {n_params / 1e6:.2f} M parameters; training {args.budget_s:.0f} s", flush=True)
        train = train_for(policy, episodes, train_idx, args.budget_s, args.batch_size, args.seed)
        print(f"[{name}] {train}", flush=True)
        t0 = time.perf_counter()
        summary = evaluate_policy(policy, episodes, val_idx, num_candidates=args.eval_candidates, seed=args.seed)
        eval_s = time.perf_counter() - t0
        plan_s = time_plan(policy, episodes, val_idx[0], M=args.eval_candidates, repeats=1 if name == "thesis" else 3)
        ckpt = Path(args.checkpoints) / name
        policy.save_pretrained(ckpt)
        record = {"candidate": name, "overrides": {k: v for k, v in overrides.items()}, "params": n_params,
                  "train": train, "eval_s": eval_s, "plan_s": plan_s, "plan_candidates": args.eval_candidates,
                  "eval_actions": args.eval_actions, "validation": json_ready(summary), "checkpoint": str(ckpt),
                  "dataset": {"root": str(root), "demos": args.demos, "train": len(train_idx), "validation": len(val_idx)},
                  "budget_s": args.budget_s, "batch_size": args.batch_size, "stamp": stamp(args.seed)}
        (RESULTS / f"{name}.json").write_text(json.dumps(record, indent=2, default=float))
        m = summary["mean"]
        print(f"[{name}] plan M={args.eval_candidates}: {plan_s:.3f} s; endpoint single {m['single']['endpoint_error_m']:.4f}"
              + (f", selected {m['selected']['endpoint_error_m']:.4f}" if "selected" in m else ""), flush=True)
    return 0


def cmd_samplers(args) -> int:
    from lerobot_particle.policy import ParticleDiffusionPolicy
    from lerobot_particle.policy.validation import evaluate_policy, json_ready, load_prepared_episodes

    root = Path(args.data_root)
    episodes = load_prepared_episodes(root)
    val_idx = [i for i in episodes.split("validation") if args.eval_actions == "all" or episodes.tasks[i] in args.eval_actions.split(",")]
    ckpt = Path(args.checkpoints) / args.candidate
    out = {"candidate": args.candidate, "samplers": {}, "stamp": stamp(args.seed)}
    for name, kw in SAMPLERS.items():
        policy = ParticleDiffusionPolicy.from_pretrained(ckpt, **{})
        for k, v in kw.items():
            setattr(policy.config, k, v)
        from lerobot_particle.policy.modeling_particle import make_noise_scheduler

        policy.model.noise_scheduler = make_noise_scheduler(policy.config)
        summary = evaluate_policy(policy, episodes, val_idx, num_candidates=20, seed=args.seed)
        plan_s = time_plan(policy, episodes, val_idx[0], M=20)
        out["samplers"][name] = {"plan_s": plan_s, "validation": json_ready(summary)}
        print(f"[{args.candidate} {name}] plan {plan_s:.3f} s, endpoint single {summary['mean']['single']['endpoint_error_m']:.4f}, "
              f"selected {summary['mean']['selected']['endpoint_error_m']:.4f}", flush=True)
    (RESULTS / f"samplers_{args.candidate}.json").write_text(json.dumps(out, indent=2, default=float))
    return 0


ROWS = ("endpoint_error_m", "trajectory_length_error_m", "centroid_trajectory_error_m", "mean_per_timestep_error_m",
        "chamfer_distance_m", "hausdorff_distance_m", "mean_rotation_deg", "mean_inter_object_distance_m",
        "mean_relative_rotation_deg", "mahalanobis_sq")


def cmd_report(args) -> int:
    records = [json.loads(p.read_text()) for p in sorted(RESULTS.glob("*.json")) if not p.name.startswith("samplers_")]
    samplers = [json.loads(p.read_text()) for p in sorted(RESULTS.glob("samplers_*.json"))]
    if not records:
        print("no results; run `compare_backbones.py run` first", file=sys.stderr)
        return 1
    lines = ["# Backbone comparison (generated by `benchmarks/compare_backbones.py report`; do not edit)", ""]
    for r in records:
        s = r["stamp"]
        lines.append(f"- `{r['candidate']}`: commit {s['commit']}{' (dirty)' if s['dirty'] else ''}, seed {s['seed']}, "
                     f"{s['machine']}, torch {s['torch']} ({s['torch_threads']} threads), {s['date_utc']}")
    d = records[0]["dataset"]
    lines += ["", f"Dataset: synthetic prepared pick/pour/place, {d['demos']} demonstrations, {d['train']} training samples, "
              f"{d['validation']} validation samples evaluated (actions: {records[0]['eval_actions']}). "
              f"Each candidate trained for {records[0]['budget_s']:.0f} s of CPU time (1 torch thread, i.e. one dedicated core), "
              f"batch {records[0]['batch_size']}. Plan times are wall clock (median of 3) for the full plan: sampling + "
              f"selection + correction + poses, on the shared machine (other jobs ran beside these), so they vary by some "
              f"tens of percent between runs; `bench_policy.py` measures latency on its own. The final loss is the "
              f"training loss of each model's own target (ε or X_0), not comparable across prediction types.", "",
              "| candidate | params (M) | train steps | CPU s/step (b16) | final loss | plan s (M) |", "|---|---|---|---|---|---|"]
    for r in records:
        t = r["train"]
        lines.append(f"| {r['candidate']} | {r['params'] / 1e6:.2f} | {t['steps']} | {t['step_s']:.3f} | {t['final_loss']:.4f} | "
                     f"{r['plan_s']:.3f} ({r['plan_candidates']}) |")
    for variant, title in (("single", "Single sample, no optimisation (Table 5.1 analogue)"),
                           ("selected", "M = 20 with Mahalanobis selection (Table 5.2 analogue)"),
                           ("selected_corrected", "M = 20, selection + rotation correction (what the planner executes)")):
        have = [r for r in records if variant in r["validation"]["mean"]]
        if not have:
            continue
        lines += ["", f"## {title}", "", "| metric | " + " | ".join(r["candidate"] for r in have) + " |",
                  "|---|" + "---|" * len(have)]
        for k in ROWS:
            lines.append(f"| {k} | " + " | ".join(f"{r['validation']['mean'][variant][k]:.4f}" for r in have) + " |")
    eligible = [r for r in records if r["plan_candidates"] == 20 and r["plan_s"] <= PLAN_TARGET_S and "selected" in r["validation"]["mean"]]
    if eligible:
        best = min(eligible, key=lambda r: r["validation"]["mean"]["selected"]["endpoint_error_m"])
        lines += ["", f"**Choice** (rule: M = 20 plan ≤ {PLAN_TARGET_S:.0f} s, then lowest endpoint error after selection): "
                  f"`{best['candidate']}`."]
    for sm in samplers:
        stamp = f"M = 20; commit {sm['stamp']['commit']}, {sm['stamp']['machine']}"
        lines += ["", f"## Samplers on the trained `{sm['candidate']}` ({stamp})", "",
                  "| sampler | plan s | endpoint single | endpoint selected | chamfer selected | mahalanobis selected |",
                  "|---|---|---|---|---|---|"]
        for name, v in sm["samplers"].items():
            m = v["validation"]["mean"]
            lines.append(f"| {name} | {v['plan_s']:.3f} | {m['single']['endpoint_error_m']:.4f} | "
                         f"{m['selected']['endpoint_error_m']:.4f} | "
                         f"{m['selected']['chamfer_distance_m']:.4f} | {m['selected']['mahalanobis_sq']:.3f} |")
    DOC.parent.mkdir(parents=True, exist_ok=True)
    DOC.write_text("\n".join(lines) + "\n")
    def lean(r):  # the merged JSON keeps means; per-sample rows stay in the run files
        r = json.loads(json.dumps(r, default=float))
        for v in [r.get("validation")] + [s.get("validation") for s in r.get("samplers", {}).values()]:
            if v:
                v.pop("per_sample", None)
        return r

    (DOC.with_suffix(".json")).write_text(json.dumps({"candidates": [lean(r) for r in records],
                                                      "samplers": [lean(s) for s in samplers]}, indent=2))
    print("\n".join(lines))
    return 0


def main(argv=None) -> int:
    torch.set_num_threads(int(os.environ.get("BENCH_THREADS", "1")))
    import lerobot_policy_particle  # noqa: F401  registers the policy

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--data-root", default="/tmp/lerobot_particle_bench/synthetic_40_seed0")
    common.add_argument("--checkpoints", default="/tmp/lerobot_particle_bench/checkpoints")
    common.add_argument("--demos", type=int, default=40)
    common.add_argument("--seed", type=int, default=0)
    common.add_argument("--eval-actions", default="pour", help="comma-separated labels, or 'all'")
    r = sub.add_parser("run", parents=[common])
    r.add_argument("--candidates", default="unet1d_32_x0")
    r.add_argument("--budget-s", type=float, default=180.0)
    r.add_argument("--batch-size", type=int, default=16)
    r.add_argument("--eval-candidates", type=int, default=20)
    r.set_defaults(func=cmd_run)
    s = sub.add_parser("samplers", parents=[common])
    s.add_argument("--candidate", default="unet1d_32_x0")
    s.set_defaults(func=cmd_samplers)
    rep = sub.add_parser("report", parents=[common])
    rep.set_defaults(func=cmd_report)
    args = p.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
