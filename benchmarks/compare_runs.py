"""Whether two main-job run folders hold the same job: a change that must not alter behaviour is
checked by running ``lerobot-particle main-job`` before and after it on one machine and comparing.

    python benchmarks/compare_runs.py BEFORE AFTER [--json out.json]

Compares the datasets' frames and the checkpoint's weights by content hash
(``provenance.content_sha256``), its config as read, every metric of ``validation/validation.json``, and every
``<split>/report.json`` trial for trial, without what records time, paths, the commit or the
installed packages. Exits 1 when anything differs, naming it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from lerobot_particle.evaluation.commands import MAIN_JOB_CHECKPOINT as CHECKPOINT
from lerobot_particle.evaluation.grid import comparable
from lerobot_particle.provenance import DATASET_CONTENT, content_sha256

#: report meta fields that name the run (its folder, commit, machine state), not its behaviour
RUN_FIELDS = ("policy_path", "policy_sha256", "commit", "packages", "python", "machine")


def _report(path: Path) -> dict:
    report = comparable(json.loads(path.read_text()))
    report["meta"] = {k: v for k, v in report["meta"].items() if k not in RUN_FIELDS}
    return report


def _validation(path: Path) -> dict:
    data = json.loads(path.read_text())
    return {k: data.get(k) for k in ("count", "num_candidates", "variants", "mean", "by_action", "per_sample",
                                     "demonstration_mahalanobis_sq")}


def _differences(a, b, path="") -> list[tuple[str, float | None]]:
    """(field path, largest absolute difference where both are numbers) of what differs."""
    if isinstance(a, dict) and isinstance(b, dict):
        return [d for k in sorted(set(a) | set(b), key=str) for d in _differences(a.get(k), b.get(k), f"{path}.{k}")]
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in _differences(x, y, f"{path}[{i}]")]
    if a == b:
        return []
    numbers = all(isinstance(v, int | float) and not isinstance(v, bool) for v in (a, b))
    return [(path, abs(a - b) if numbers else None)]


def compare(before: Path, after: Path) -> dict:
    rows = {}
    for name, rel, include in (("raw", Path("raw"), DATASET_CONTENT), ("prepared", Path("prepared"), DATASET_CONTENT),
                               ("weights", CHECKPOINT, ("model.safetensors",))):
        a, b = content_sha256(before / rel, include), content_sha256(after / rel, include)
        rows[name] = {"same": a == b and a is not None, "before": a, "after": b}
    ca, cb = before / CHECKPOINT / "config.json", after / CHECKPOINT / "config.json"
    rows["policy config"] = {"same": ca.is_file() and cb.is_file()  # as read: the key order may change
                             and json.loads(ca.read_text()) == json.loads(cb.read_text())}
    va, vb = before / "validation" / "validation.json", after / "validation" / "validation.json"
    if va.is_file() or vb.is_file():
        rows["validation"] = {"same": va.is_file() and vb.is_file() and _validation(va) == _validation(vb)}
    for report in sorted({p.parent.name for root in (before, after) for p in root.glob("*/report.json")}):
        ra, rb = before / report / "report.json", after / report / "report.json"
        same = ra.is_file() and rb.is_file() and _report(ra) == _report(rb)
        trials = json.loads(rb.read_text())["summary"] if rb.is_file() else None
        rows[report] = {"same": same, "after_summary": {k: trials[k] for k in ("success", "trials")} if trials else None}
        if not same and ra.is_file() and rb.is_file():
            rows[report]["differences"] = _differences(_report(ra), _report(rb))
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("before", type=Path)
    p.add_argument("after", type=Path)
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    rows = compare(args.before, args.after)
    for name, row in rows.items():
        print(f"{'same   ' if row['same'] else 'DIFFERS'}  {name}")
        for field, delta in row.get("differences", [])[:20]:
            print(f"           {field}" + ("" if delta is None else f"  (by {delta:.3g})"))
    if args.json:
        from lerobot_particle.provenance import provenance

        args.json.write_text(json.dumps({"meta": provenance(), "before": str(args.before), "after": str(args.after),
                                         "compared": rows}, indent=2))
    return 0 if all(row["same"] for row in rows.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
