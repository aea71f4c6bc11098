"""Two sections of the results page: how well the tracks were seen, and this checkpoint against an
earlier page's reports on the same splits and trial seeds (``lerobot-particle results --compare``)."""

from __future__ import annotations

import json
from pathlib import Path

from .registry import RESULT_ROWS
from .stats import compare_rates, format_rate

#: what benchmarks/tracking_error.py writes into the run folder; the archive keeps it
TRACKING_BENCHMARK = "tracking_error.json"


def _mm(row: dict) -> str:
    if row.get("median_mm") is None:
        return "no valid reading"
    return f"{row['median_mm']:.1f} / {row['p95_mm']:.1f}"


def tracking_section(runs_dir: Path) -> str:
    """The main job's tracks against the simulator's truth (its ``pipeline.json`` / ``main_job.json``)
    and, when found, ``tracking_error.json`` (the printed and plain objects and the simulated
    tracker on the same demonstrations)."""
    job = next((p for p in (runs_dir / "pipeline.json", runs_dir / "main_job.json") if p.is_file()), None)
    record = json.loads(job.read_text()) if job else {}
    tracking = record.get("tracking")
    bench = runs_dir / TRACKING_BENCHMARK
    if not tracking and not bench.is_file():
        return ""
    out = ["\n## Seeing: the tracks against the simulator's truth\n",
           "Per object, the median / 95th-percentile error (mm) of the valid readings of the particles seeded in the "
           "first frame, against the seed pixel's surface point (true first-frame depth) moved by the object's true "
           "motion; valid: the share of those readings the tracker reported (docs/data.md, 'The pixel tracker').\n",
           "| demonstrations | setting | bottle (mm) | bottle valid | cup (mm) | cup valid | tracker s / demo "
           "| seed | commit |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]

    def row(what: str, setting: str, t: dict, seed, commit) -> str:
        per_demo = t.get("tracker_s_per_demo")
        return (f"| {what} | {setting} | {_mm(t['bottle'])} | {100 * t['bottle']['valid_share']:.0f} % | "
                f"{_mm(t['cup'])} | {100 * t['cup']['valid_share']:.0f} % | "
                f"{'–' if per_demo is None else f'{per_demo:.2f}'} | {seed} | `{commit}` |")

    if tracking:
        prov = record.get("provenance", {})
        out.append(row(f"the main job's {record['config']['demos']}", "the collect default", tracking,
                       prov.get("seed"), prov.get("commit")))
    if bench.is_file():
        data = json.loads(bench.read_text())
        meta = data["meta"]
        for r in data["rows"]:
            if r["setting"].startswith("main job"):
                continue
            out.append(row(f"the first {r['demos']}", r["setting"], r, meta.get("seed"), meta.get("commit")))
        iou = data.get("plane_mask_iou")
        if iou:
            out.append("\nThe table-plane segmenter's first-frame masks against the segmentation buffer's (IoU, median / "
                       "lowest): " + ", ".join(f"{k} {v['median']:.2f} / {v['min']:.2f}" for k, v in iou.items()) + ".")
        out.append(f"\n`{TRACKING_BENCHMARK}`: `benchmarks/tracking_error.py`, {meta.get('machine')}.")
    return "\n".join(out) + "\n"


def comparison_section(reports: dict[str, dict], earlier: dict[str, dict], earlier_dir: Path | None) -> str:
    """Each split of this page beside the same split of ``earlier`` (an earlier page's reports read
    from ``earlier_dir``, e.g. ``docs/results/archive/<page>``), on the same trial seeds; a
    difference only where the 95 % intervals do not overlap."""
    if earlier_dir is None:
        return ""
    rows = []
    for name, split in RESULT_ROWS.items():
        if name not in reports or name not in earlier:
            continue
        now, then = reports[name], earlier[name]
        seeds = {(t["configuration"], t["seed"]) for t in now["trials"]}
        if seeds != {(t["configuration"], t["seed"]) for t in then["trials"]}:
            continue  # not the same trials: no comparison
        a, b = now["summary"], then["summary"]
        verdict = compare_rates(a["success"], a["trials"], b["success"], b["trials"])
        rows.append(f"| {split.label} | {format_rate(a['success'], a['trials'])} ({a['success']}/{a['trials']}) | "
                    f"{format_rate(b['success'], b['trials'])} ({b['success']}/{b['trials']}) | {verdict} | "
                    f"`{then['meta'].get('commit')}` |")
    if not rows:
        return ""
    return ("\n## Against the earlier page\n\n"
            f"Success over all trials, this page's reports beside `{earlier_dir}`'s on the same configurations and trial "
            "seeds; 'higher' or 'lower' only where the 95 % intervals do not overlap.\n\n"
            "| experiment | this page | earlier page | this vs. earlier | earlier commit |\n| --- | --- | --- | --- | --- |\n"
            + "\n".join(rows) + "\n")
