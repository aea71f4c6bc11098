"""Planning time per trial in grid-eval reports, and whether two runs planned the same.

For each pair ``NEW=REFERENCE`` of ``report.json`` files (the same checkpoint, configurations
and seed, run at two commits), checks that every trial record is equal in every field but the
timings (the trials of ``grid.comparable``), then summarises ``plan_s`` of both: median, 90th
percentile, largest, the trials over the issue's 1.5 s, and the same over the trials whose
feasibility search went past the first candidate (``candidates_tried`` > 1).

    python benchmarks/grid_plan_times.py runs/now/ur5e_grid/report.json=runs/main/ur5e_grid/report.json ... \
        [--json docs/results/archive/arms/grid_plan_times.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

import numpy as np

from lerobot_particle.evaluation.grid import comparable

LIMIT_S = 1.5


def summary(trials: list[dict]) -> dict:
    def stats(times: list[float]) -> dict:
        if not times:
            return {"trials": 0}
        return {"trials": len(times), "median_s": statistics.median(times), "p90_s": float(np.percentile(times, 90)),
                "max_s": max(times), f"over_{LIMIT_S}_s": sum(t > LIMIT_S for t in times)}

    return {"all": stats([t["plan_s"] for t in trials]),
            "searched_past_first": stats([t["plan_s"] for t in trials if t.get("candidates_tried", 1) > 1])}


def compare(new_path: Path, ref_path: Path) -> dict:
    new, ref = (json.loads(Path(p).read_text()) for p in (new_path, ref_path))
    ref_trials = {(t["configuration"], t["trial"]): t for t in comparable(ref)["trials"]}
    differ = []
    for t in comparable(new)["trials"]:
        r = ref_trials.get((t["configuration"], t["trial"]))
        fields = sorted(k for k in set(t) | set(r or {}) if r is None or t.get(k) != r.get(k))
        if fields:
            differ.append({"configuration": t["configuration"], "trial": t["trial"], "fields": fields})
    meta = {k: new["meta"].get(k) for k in ("commit", "machine", "seed")}
    ref_meta = {k: ref["meta"].get(k) for k in ("commit", "machine", "seed")}
    return {"report": str(new_path), "reference": str(ref_path), "meta": meta, "reference_meta": ref_meta,
            "trials": len(new["trials"]), "trials_differing_beyond_timing": differ,
            "plan_s": summary(new["trials"]), "reference_plan_s": summary(ref["trials"])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("pairs", nargs="+", metavar="NEW=REFERENCE")
    parser.add_argument("--json", help="also write the result here")
    args = parser.parse_args()
    rows = []
    for pair in args.pairs:
        if "=" not in pair:
            parser.error(f"{pair!r}: expected NEW=REFERENCE (two report.json paths)")
        new, ref = pair.split("=", 1)
        rows.append(compare(Path(new), Path(ref)))
    for r in rows:
        a, b = r["plan_s"]["all"], r["reference_plan_s"]["all"]
        d, e = r["plan_s"]["searched_past_first"], r["reference_plan_s"]["searched_past_first"]
        print(f"{r['report']} ({r['meta']['commit']}) against {r['reference']} ({r['reference_meta']['commit']}): "
              f"{r['trials']} trials, {len(r['trials_differing_beyond_timing'])} differ beyond the timings")
        print(f"  plan_s median {b['median_s']:.2f} -> {a['median_s']:.2f} s, largest {b['max_s']:.2f} -> {a['max_s']:.2f} s, "
              f"over {LIMIT_S} s {b[f'over_{LIMIT_S}_s']} -> {a[f'over_{LIMIT_S}_s']}")
        if d["trials"]:
            print(f"  searched past the first candidate ({d['trials']}): median {e['median_s']:.2f} -> "
                  f"{d['median_s']:.2f} s, largest {e['max_s']:.2f} -> {d['max_s']:.2f} s")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
