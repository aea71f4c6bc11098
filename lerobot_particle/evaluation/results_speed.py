"""The results page's speed section: the before/after benchmarks of ``benchmarks/`` found in the
runs folder (``bench_train_step.json``, ``bench_plan_times.json``, ``bench_closed_loop.json``),
each measured in one run on one machine, before (an earlier commit's code) beside after."""

from __future__ import annotations

import json
from pathlib import Path

#: the benchmark files the page reads (and ``publish.archive_reports`` copies), by what they measure
SPEED_BENCHMARKS = {"bench_train_step.json": "benchmarks/bench_train_step.py",
                    "bench_plan_times.json": "benchmarks/bench_plan_times.py",
                    "bench_closed_loop.json": "benchmarks/bench_closed_loop.py"}


def _train_rows(data: dict) -> list[str]:
    b, a = data["sides"]["before"], data["sides"]["after"]
    meta = data["meta"]
    rows = ["\n**Training step** (the real `lerobot-train`, the compact default at batch 16, "
            f"{meta['steps']} steps x {meta['rounds']} rounds alternating, medians; `bench_train_step.json`, "
            f"{meta.get('machine')}, seed {meta.get('seed')}):\n",
            "| code | prepared format | loader (ms / batch) | update (s) | data (s) | step (s) |",
            "| --- | --- | --- | --- | --- | --- |"]
    for name, s in (("before", b), ("after", a)):
        rows.append(f"| {name} `{s['commit']}` | {s['prepared_format']} | {s['batch_ms']:.1f} | {s['update_s']:.3f} | "
                    f"{s['data_s']:.3f} | {s['step_s']:.3f} |")
    rows.append(f"\nStep after / before: **{data['step_ratio']:.2f}**; the loader alone: {data['loader_ratio']:.2f}.")
    return rows


def _plan_rows(data: dict) -> list[str]:
    meta = data["meta"]
    rows = ["\n**Planning with the feasibility search** (the first `select_action` of each trial, "
            f"{meta['trials_per_configuration']} trial(s) per configuration of each arm's split, one torch thread; "
            f"`bench_plan_times.json`, {meta.get('machine')}, seed {meta.get('seed')}):\n",
            "| arm | code | denoising steps | median (s) | p90 (s) | largest (s) | past the first candidate: trials, "
            "median, largest (s) | feasible |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for arm, sides in data["arms"].items():
        for name in ("before", "after"):
            s = sides[name]
            steps = s.get("overrides", {}).get("num_inference_steps", "checkpoint's")
            past = ("–" if not s["past_first_trials"] else
                    f"{s['past_first_trials']}, {s['past_first_median_s']:.2f}, {s['past_first_max_s']:.2f}")
            rows.append(f"| {arm} | {name} `{s['commit']}` | {steps} | {s['median_s']:.2f} | {s['p90_s']:.2f} | "
                        f"{s['max_s']:.2f} | {past} | {s['feasible']}/{s['trials']} |")
    return rows


def _loop_rows(data: dict) -> list[str]:
    rows = ["\n**Closed loop** (one Franka episode; observe: render and perceive one frame, plan: a full plan with "
            "the default candidates and the feasibility search; `bench_closed_loop.json`):\n",
            "| code | perception | denoising steps | observe (ms) | plan (s, median) | replanning (Hz) | machine |",
            "| --- | --- | --- | --- | --- | --- | --- |"]
    for name in ("before", "after"):
        r = data[name]
        rows.append(f"| {name} `{r['code']}` | {r['perception']} | {r['num_inference_steps']} | {r['observe_ms']:.0f} | "
                    f"{r['plan_s_median']:.3f} | {r['replan_rate_hz']:.2f} | {r.get('machine')} |")
    return rows


def speed_section(runs_dir: Path) -> str:
    """The section, from the benchmark files in ``runs_dir``; empty when it holds none."""
    found = {name: json.loads((Path(runs_dir) / name).read_text()) for name in SPEED_BENCHMARKS
             if (Path(runs_dir) / name).is_file()}
    if not found:
        return ""
    out = ["\n## Speed: before and after, side by side\n",
           "Each table is one run of its benchmark on one machine: the code of an earlier commit (before) and this "
           "commit's (after) on the same inputs, alternating (`benchmarks/before_after.py`).\n"]
    builders = {"bench_train_step.json": _train_rows, "bench_plan_times.json": _plan_rows,
                "bench_closed_loop.json": _loop_rows}
    for name, data in found.items():
        out += builders[name](data)
        out.append(f"\n`{name}`: `{SPEED_BENCHMARKS[name]}`.")
    return "\n".join(out) + "\n"
