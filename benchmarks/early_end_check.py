"""Does ending a trial early change its outcome? Reads ``grid-eval --full-episodes`` reports, whose
trials ran every step and recorded, in ``when_settled``, the outcome at the step where the default
rule (``grid.run_trial``: the plan executed and the grains settled for ``SETTLED_STEPS_TO_END``
steps) would have ended them, and counts the trials whose outcome, success and grain counts
there equal the final ones.

    python benchmarks/early_end_check.py docs/results/archive/early_end/franka_grid docs/results/archive/early_end/kinova_row2 \\
        --json docs/results/archive/early_end/check.json
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path


def check(report_dir: str) -> dict:
    report = json.loads((Path(report_dir) / "report.json").read_text())
    if report["meta"].get("stop_when_settled") is not False:
        raise SystemExit(f"{report_dir}: not a --full-episodes run (meta.stop_when_settled is "
                         f"{report['meta'].get('stop_when_settled')!r}); re-run grid-eval with --full-episodes")
    trials = report["trials"]
    fired = [t for t in trials if t.get("settled_end_step") is not None]
    same = [t for t in fired if (t["when_settled"]["outcome"], t["when_settled"]["is_success"], t["when_settled"]["grains"])
            == (t["outcome"], t["is_success"], t["grains"])]
    ends = [t["settled_end_step"] for t in fired]
    return {"report": str(report_dir), "robot": report["meta"]["robot"], "commit": report["meta"]["commit"],
            "machine": report["meta"]["machine"], "seed": report["meta"]["seed"],
            "episode_length": report["meta"].get("episode_length"), "trials": len(trials),
            "rule_fired": len(fired), "same_outcome_and_grains": len(same),
            "differing": [(t["configuration"], t["trial"]) for t in fired if t not in same],
            "never_fired": [(t["configuration"], t["trial"], t["outcome"]) for t in trials if t not in fired],
            "end_step_median": statistics.median(ends) if ends else None, "end_step_max": max(ends) if ends else None,
            "steps_run": sum(t["steps"] for t in trials),
            "steps_with_the_rule": sum(t["settled_end_step"] or t["steps"] for t in trials)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("reports", nargs="+", help="grid-eval --full-episodes output folders")
    parser.add_argument("--json", help="also write the result here")
    args = parser.parse_args()
    result = [check(r) for r in args.reports]
    for r in result:
        print(f"{r['report']} ({r['robot']}, seed {r['seed']}, {r['commit']}): the rule ended {r['rule_fired']}/{r['trials']} "
              f"trials, at step {r['end_step_median']} (median; largest {r['end_step_max']}) of {r['episode_length']}; "
              f"outcome and grains there = final: {r['same_outcome_and_grains']}/{r['rule_fired']}; "
              f"control steps {r['steps_run']} -> {r['steps_with_the_rule']}")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
