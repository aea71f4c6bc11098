"""The results page's section on the amount asked: ``amount-eval``'s fill x request grid,
open and closed loop, and the cup-content estimator's error (``benchmarks/bench_cup_content.py``)."""

from __future__ import annotations

import json
import statistics
from pathlib import Path

from .registry import AMOUNT, AMOUNT_FILLS, AMOUNT_REQUESTS, AMOUNT_VARIANTS
from .stats import compare_rates, format_rate, wilson_interval

MODES = ("closed", "open")
#: the policy overrides amount-eval always passes (the loop, the arm, the protocol); the page names any other
ROUTINE_OVERRIDES = ("replan_hz", "feasibility_arm", "protocol")
#: the cup-content estimator's benchmark in the run folder (``benchmarks/bench_cup_content.py --json``)
AMOUNT_BENCHMARK = "cup_content.json"


def _met(trials: list[dict]) -> tuple[int, int, list[float]]:
    """(met, trials, absolute errors in grains) over trials with an amount grade; a trial not executed
    or faulted meets nothing and has no error."""
    met = sum(1 for t in trials if (t.get("amount") or {}).get("outcome") == "met"
              and t["outcome"] not in ("infeasible", "sim_fault"))
    errors = [abs(t["amount"]["error_grains"]) for t in trials
              if t.get("amount") and t["amount"].get("outcome") != "sim_fault" and t["outcome"] != "sim_fault"]
    return met, len(trials), errors


def _cell(report: dict | None) -> str:
    return "–" if report is None else f"{_met(report['trials'])[0]}/{len(report['trials'])}"


def _total(trials: list[dict]) -> str:
    met, n, errors = _met(trials)
    lo, hi = wilson_interval(met, n)
    median = f"{statistics.median(errors):.1f}" if errors else "–"
    infeasible = sum(1 for t in trials if t["outcome"] == "infeasible")
    return (f"{met}/{n} = {100 * met / n:.1f} % [{100 * lo:.1f}–{100 * hi:.1f}], median |error| {median} grains"
            + (f" ({infeasible} not executed: infeasible)" if infeasible else ""))


#: the amount split's reports per checkpoint: ``<prefix>_<cell>/<mode>`` in the run folder, and what the checkpoint is
CHECKPOINTS = (("amount", "the main job's checkpoint, not conditioned on the amount: open loop it pours what its plan pours"),
               ("amount_conditioned", "the amount job's checkpoint (`main-job --fills ... --pour-amounts ...`): "
                                      "conditioned on the fill level and the share asked"))


def _grid(reports: dict) -> str:
    """One checkpoint's fill x request table and totals."""
    rows = []
    for fill in AMOUNT_FILLS:
        cells = []
        for request in AMOUNT_REQUESTS:
            name = f"f{round(100 * fill)}_a{round(100 * request)}"
            closed, opened = (_cell(reports.get((name, mode))) for mode in MODES)
            cells.append(f"{closed} ({opened})")
        rows.append(f"| {100 * fill:.0f} % | " + " | ".join(cells) + " |")
    totals = []
    for mode in MODES:
        every = [t for (_, m), r in reports.items() if m == mode for t in r["trials"]]
        part = [t for (name, m), r in reports.items() if m == mode and not name.endswith("_a100") for t in r["trials"]]
        if every:
            totals.append(f"- {mode} loop, every cell: {_total(every)}; the requests below 100 %: {_total(part)}.")
    meta = next(iter(reports.values()))["meta"]
    configurations = "; ".join(f"{mode} loop: {', '.join(c)}" for mode in MODES if (c := sorted(
        {t["configuration"] for (_, m), r in reports.items() if m == mode for t in r["trials"]})))
    commits = ", ".join(f"`{c}`" for c in dict.fromkeys(r["meta"].get("commit") for r in reports.values()))
    checkpoints = ", ".join(f"`{c[:8]}`" for c in dict.fromkeys(r["meta"].get("policy_sha256") or "–" for r in reports.values()))
    settings = ", ".join(dict.fromkeys(f"`{k}={json.dumps(v)}`" for r in reports.values()
                                       for k, v in (r["meta"].get("policy_overrides") or {}).items() if k not in ROUTINE_OVERRIDES))
    return (f"Configurations: {configurations}. Seed {meta.get('seed')}, machine: {meta.get('machine', '–')}, commit "
            f"{commits}, checkpoint {checkpoints}" + (f", its settings overridden: {settings}" if settings else "") + ".\n\n"
            "| fill | 25 % asked | 50 % asked | 75 % asked | 100 % asked |\n| --- | --- | --- | --- | --- |\n"
            + "\n".join(rows) + "\n\n" + "\n".join(totals) + "\n")


def _variants(runs_dir: Path, read_report) -> str:
    """The closed loop with one part changed (``amount-eval --variant``) beside the main checkpoint's default,
    on the cells and trial seeds both ran; empty without a variant's report."""
    default = {name: read_report(p) for name in AMOUNT if (p := runs_dir / f"amount_{name}" / "closed" / "report.json").is_file()}
    rows = []
    for variant, (label, _) in AMOUNT_VARIANTS.items():
        reports = {name: read_report(p) for name in AMOUNT
                   if (p := runs_dir / f"amount_{variant}_{name}" / "closed" / "report.json").is_file()}
        if not reports:
            continue
        seeds = {(name, t["seed"]) for name, r in reports.items() for t in r["trials"]}
        trials = [t for r in reports.values() for t in r["trials"]]
        base = [t for name, r in default.items() for t in r["trials"] if (name, t["seed"]) in seeds]
        met, n, errors = _met(trials)
        base_met, base_n, _ = _met(base)
        infeasible = sum(1 for t in trials if t["outcome"] == "infeasible")
        median = f"{statistics.median(errors):.1f}" if errors else "–"
        commits = ", ".join(f"`{c}`" for c in dict.fromkeys(r["meta"].get("commit") for r in reports.values()))
        rows.append(f"| {label} | {format_rate(met, n)} ({met}/{n}) | {format_rate(base_met, base_n)} ({base_met}/{base_n}) | "
                    f"{compare_rates(met, n, base_met, base_n)} | {median} | {infeasible} | {commits} |")
    if not rows:
        return ""
    return ("\n**What each part earns: the main job's checkpoint, closed loop, one part changed** (`amount-eval --variant "
            "NAME`; the default on the same cells and trial seeds beside it; 'higher' or 'lower' only where the 95 % "
            "Wilson intervals do not overlap).\n\n"
            "| variant | met | the default, met | vs. the default | median abs. error (grains) | not executed | commit |\n"
            "| --- | --- | --- | --- | --- | --- | --- |\n" + "\n".join(rows) + "\n")


def amount_section(runs_dir: Path, read_report) -> str:
    """Per checkpoint (:data:`CHECKPOINTS`) the fill x request grid: per cell the trials that met the amount,
    closed loop (open loop), and the totals with Wilson intervals; empty without an ``amount_*`` report (read
    by ``read_report(path)``)."""
    tables = []
    for prefix, what in CHECKPOINTS:
        reports = {(name, mode): read_report(p) for name in AMOUNT for mode in MODES
                   if (p := runs_dir / f"{prefix}_{name}" / mode / "report.json").is_file()}
        if reports:
            tables.append(f"**{what[0].upper() + what[1:]}.** " + _grid(reports))
    if not tables:
        return ""
    estimator = ""
    if (p := runs_dir / AMOUNT_BENCHMARK).is_file():
        e = json.loads(p.read_text())
        if e.get("calibration_grains"):
            fitted = ("the calibration " + ", ".join(f"{x:g} → {n:.1f}" for x, n in zip(e["calibration_grain_volumes"],
                                                                                   e["calibration_grains"]))
                      + " (grain volumes under the surface seen → grains)")
        else:
            fitted = f"φ = {e['packing']:.3f}, k = {e['packing_slope']:.2e}"
        estimator = (f"\nThe cup-content estimator against the simulator's count, on {e['test_episodes']} human pours "
                     f"of seed {e['test_seed']} ({fitted} fitted on seed {e['fit_seed']}): median error "
                     f"{e['median_abs_error_grains_every_frame']:.2f} grains over every "
                     f"frame ({e['frames']}; 90th percentile {e['p90_abs_error_grains_every_frame']:.1f}), "
                     f"{e['median_abs_error_grains_settled']:.2f} once settled (largest "
                     f"{e['max_abs_error_grains_settled']:.1f}); commit `{e.get('commit', '–')}`, "
                     f"`benchmarks/bench_cup_content.py`.\n")
    return ("\n## The amount asked (beyond the thesis, its 6.2)\n\n"
            "gym_pour's bottle filled to a share of its grain capacity (189 grains full), asked for a share of its "
            "content (`grid-eval --fill F --pour-amount A`, `lerobot-particle amount-eval`), Franka, lifted, one trial "
            "per cell and configuration of the 12-configuration subset. Met: the cup holds the request within 10 % of "
            "the content, under 10 % spilled (gym_pour's `info[\"amount\"]`). The closed loop watches the cup fill "
            "through the depth frames of the camera above it and ends the pour at the amount (docs/policy.md, \"The "
            "amount asked\"); the open loop pours what its plan pours. Cells: closed loop met (open loop met).\n\n"
            + "\n".join(tables) + _variants(runs_dir, read_report) + estimator)
