"""The results page's section on the hard splits: what each part earns where the default still fails.

For each hard split (the whole table's held-out corner, each obstacle) one row per variant: the
default, the non-learned reference, Table 5.4's variants and the split's own controls (the grid
model, the model blind to the scene cloud). Each variant is set beside the default on the same
trial seeds. Obstacle rows also count the trials in which the bottle, the arm or the hand touched
the obstacle.
"""

from __future__ import annotations

from .registry import HARD_OBSTACLES, HARD_TABLE, OBSTACLE_KINDS
from .report import summarize
from .stats import compare_rates, format_rate

#: (section heading, the default split, its variants) of each hard split
_GROUPS = (("the whole table, cup in the held-out corner (96 placements)", "table_held_out",
            [n for n in HARD_TABLE if n != "table_held_out"]),
           *((f"obstacle: {kind} (12 configurations x 4)", f"obstacle_{kind}",
              [n for n in HARD_OBSTACLES if n.startswith(f"obstacle_{kind}_") or n == f"reference_obstacle_{kind}"])
             for kind in OBSTACLE_KINDS))


def _touched(trials: list[dict]) -> str:
    with_obstacle = [t for t in trials if "obstacle" in t]
    if not with_obstacle:
        return "–"
    return f"{sum(1 for t in with_obstacle if t['obstacle'].get('touched'))}/{len(with_obstacle)}"


def _rate(success: int, n: int) -> str:
    return f"{format_rate(success, n)} ({success}/{n})"


def _provenance(meta: dict) -> str:
    """The seed, commit and checkpoint cells of a report's row."""
    sha = meta.get("policy_sha256")
    return f"{meta.get('seed')} | `{meta.get('commit')}` | " + (f"`{sha[:8]}`" if sha else "–")


def hard_splits_section(reports: dict[str, dict]) -> str:
    """Markdown: per hard split its variants' success (executed trials, then all) against the default's.

    Variants without a report are left to the page's "Not measured on this checkpoint".
    """
    splits = {**HARD_TABLE, **HARD_OBSTACLES}
    blocks = []
    for title, default, variants in _GROUPS:
        if default not in reports:
            continue
        d = reports[default]["summary"]
        rows = [f"| {splits[default].label} (the default) | {_rate(d['success'], d['valid_trials'])} | "
                f"{_rate(d['success'], d['trials'])} | – | {_touched(reports[default]['trials'])} | "
                f"{_provenance(reports[default]['meta'])} |"]
        for name in (n for n in variants if n in reports):
            s = summarize(reports[name]["trials"])
            rows.append(f"| {splits[name].label} | {_rate(s['success'], s['valid_trials'])} | "
                        f"{_rate(s['success'], s['trials'])} | "
                        f"{compare_rates(s['success'], s['trials'], d['success'], d['trials'])} | "
                        f"{_touched(reports[name]['trials'])} | {_provenance(reports[name]['meta'])} |")
        blocks.append(f"### {title}\n\n| variant | success (executed) | success (all trials) | vs. the default, all "
                      f"trials | touched the obstacle | seed | commit | checkpoint |\n"
                      f"| --- | --- | --- | --- | --- | --- | --- | --- |\n" + "\n".join(rows) + "\n")
    if not blocks:
        return ""
    machines = ", ".join(dict.fromkeys(str(reports[n]["meta"].get("machine")) for n in splits if n in reports))
    return ("\n## The hard splits: what each part earns\n\n"
            "Where the grid no longer tells the variants apart: the whole table (demonstrations anywhere on about "
            "60 x 40 cm but the far left corner, evaluated with the cup in that corner) and what stands in the way "
            "(a box between the objects, a second bottle beside the cup, a shelf edge above the path; "
            "docs/gym_pour.md). Each variant runs on the default's trial seeds; 'higher' or 'lower' only where "
            "the 95 % Wilson intervals over all trials do not overlap. The reference replays the nearest "
            "training demonstrations through the same planner (no model); its infeasible trials are the "
            f"demonstrations the arm cannot follow. Machine: {machines}.\n\n" + "\n".join(blocks))
