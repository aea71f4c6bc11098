"""The training step of the compact default, before and after, in one run on one machine.

For the code of ``--before`` (a commit) and of this checkout, each with its own prepared format
(``prepare`` of the same raw dataset by each code: format 2 stores each track as (T, N, 3),
format 3 flat), measures

- the loader alone: ``torch.utils.data.DataLoader`` over the ``LeRobotDataset`` at batch 16,
  ``num_workers=0`` (as the main job trains), milliseconds per batch (median of ``--batches``);
- the whole step: the real ``lerobot-train --policy.type=particle`` with the main job's flags for
  ``--steps`` steps, its own ``updt_s`` and ``data_s`` averaged over the log lines after the first
  (the first holds the warm-up), and their sum, the step.

The sides alternate over ``--rounds`` so that both meet the same machine state; the JSON holds
every round, the machine and both commits.

    .venv/bin/python benchmarks/bench_train_step.py --raw runs/main/raw --before 51311a8 \\
        [--steps 300] [--rounds 2] [--json docs/results/bench_train_step.json]
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from before_after import REPO, python, sides

LOADER = """
import json, statistics, sys, time, torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
ds = LeRobotDataset("local/bench", root=sys.argv[1])
torch.manual_seed(0)
loader = torch.utils.data.DataLoader(ds, batch_size=16, shuffle=True, num_workers=0, drop_last=True)
times, n = [], int(sys.argv[2])
while len(times) < n:
    it = iter(loader)
    while len(times) < n:
        t = time.perf_counter()
        try:
            batch = next(it)
        except StopIteration:
            break
        times.append(time.perf_counter() - t)
print(json.dumps({"batch_ms": 1000 * statistics.median(times), "action_shape": list(batch["action"].shape[1:])}))
"""

LOG = re.compile(r"step:(\S+) .* updt_s:([0-9.]+) data_s:([0-9.]+)")


def train(env: dict, prepared: Path, out: Path, steps: int, seed: int) -> dict:
    log_every = max(1, steps // 6)
    cmd = [str(Path(python()).parent / "lerobot-train"), "--policy.type=particle", "--dataset.repo_id=local/bench",
           f"--dataset.root={prepared}", "--dataset.video_backend=pyav", "--policy.device=cpu",
           "--policy.cup_centre=axis", "--policy.rigid_reference=axis", "--num_workers=0", "--policy.push_to_hub=false",
           f"--steps={steps}", "--batch_size=16", f"--save_freq={steps}", f"--log_freq={log_every}", f"--seed={seed}",
           f"--output_dir={out}", "--job_name=bench"]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=REPO)
    if proc.returncode != 0:
        raise SystemExit(f"lerobot-train failed:\n{proc.stderr[-3000:]}")
    rows = [(float(u), float(d)) for _, u, d in LOG.findall(proc.stdout + proc.stderr)]
    if len(rows) < 2:
        raise SystemExit(f"lerobot-train logged {len(rows)} step lines; raise --steps")
    rows = rows[1:]  # the first window holds the warm-up
    update, data = statistics.mean(r[0] for r in rows), statistics.mean(r[1] for r in rows)
    return {"update_s": update, "data_s": data, "step_s": update + data, "windows": len(rows)}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--raw", default=str(REPO / "runs" / "main" / "raw"), help="a raw dataset (the main job's)")
    p.add_argument("--before", default="51311a8", help="the commit to compare with")
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--batches", type=int, default=60)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default=None)
    args = p.parse_args()
    from lerobot_particle.provenance import provenance

    stack, code = sides(args.before)
    with stack, tempfile.TemporaryDirectory(prefix="bench_train_") as tmp:
        prepared, result = {}, {"sides": {}}
        for name, env, commit in code:
            prepared[name] = Path(tmp) / name / "prepared"
            proc = subprocess.run([str(Path(python()).parent / "lerobot-particle"), "prepare", "--raw", args.raw,
                                   "--output", str(prepared[name]), "--val-demos", "9", "--seed", str(args.seed),
                                   "--cup-centre", "axis"], env=env, capture_output=True, text=True, cwd=REPO)
            if proc.returncode != 0:
                raise SystemExit(f"prepare ({name}) failed:\n{proc.stderr[-3000:]}")
            fmt = json.loads((prepared[name] / "meta" / "particle.json").read_text())["format_version"]
            result["sides"][name] = {"commit": commit, "prepared_format": fmt, "rounds": []}
        for r in range(args.rounds):
            for name, env, _ in code:
                out = subprocess.run([python(), "-c", LOADER, str(prepared[name]), str(args.batches)], env=env,
                                     capture_output=True, text=True, cwd=REPO)
                if out.returncode != 0:
                    raise SystemExit(f"loader ({name}) failed:\n{out.stderr[-3000:]}")
                loader = json.loads(out.stdout.strip().splitlines()[-1])
                step = train(env, prepared[name], Path(tmp) / name / f"train{r}", args.steps, args.seed)
                result["sides"][name]["rounds"].append({**loader, **step})
                print(f"round {r} {name:6s} loader {loader['batch_ms']:5.1f} ms/batch   step {step['step_s']:.3f} s "
                      f"(update {step['update_s']:.3f} + data {step['data_s']:.3f})", flush=True)
    for s in result["sides"].values():
        for key in ("batch_ms", "update_s", "data_s", "step_s"):
            s[key] = statistics.median(r[key] for r in s["rounds"])
    b, a = result["sides"]["before"], result["sides"]["after"]
    result["step_ratio"] = a["step_s"] / b["step_s"]
    result["loader_ratio"] = a["batch_ms"] / b["batch_ms"]
    result["meta"] = {**provenance(args.seed), "raw": args.raw, "steps": args.steps, "rounds": args.rounds,
                      "batch_size": 16, "num_workers": 0}
    print(f"\n{result['meta']['machine']}; before {b['commit']} (format {b['prepared_format']}), after {a['commit']} "
          f"(format {a['prepared_format']}), {args.steps} steps x {args.rounds} rounds, batch 16")
    print("| | loader (ms / batch) | update (s) | data (s) | step (s) |\n|---|---|---|---|---|")
    for name, s in (("before", b), ("after", a)):
        print(f"| {name} | {s['batch_ms']:.1f} | {s['update_s']:.3f} | {s['data_s']:.3f} | {s['step_s']:.3f} |")
    print(f"step after / before: {result['step_ratio']:.2f}; loader: {result['loader_ratio']:.2f}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
