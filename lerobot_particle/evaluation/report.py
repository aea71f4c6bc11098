"""Grid-evaluation reports: the Table 5.3 analogue, success rates, a JSON report, a heat map.

A trial is a dict with at least ``configuration`` ("A1->C1"), ``seed``, ``outcome`` (one of
perfect / near / fail / none, or ``infeasible`` / ``sim_fault`` when it was not graded).
Every success rate comes with its 95 % Wilson score interval (``stats.py``), in the JSON and
in the table text.
"""

from __future__ import annotations

import json
import statistics
from collections import Counter
from pathlib import Path

from .stats import format_rate, wilson_interval

OUTCOMES = ("perfect", "near", "fail", "none")
#: the full task's failed pours that the hold explains (gym_pour.grading.HOLD_OUTCOMES): executed, failed
HOLD_OUTCOMES = ("dropped", "knocked_over", "slipped")
NOT_EXECUTED = ("infeasible", "sim_fault")
POSITIONS = ("A1", "B1", "C1", "A2", "B2", "C2")
#: the configuration of every trial on a table placement (gym_pour.placement.TABLE_CONFIGURATION)
TABLE_CONFIGURATION = "table"


def split_configuration(name: str) -> tuple[str, str]:
    bottle, cup = name.split("->")
    return bottle.strip(), cup.strip()


def summarize(trials: list[dict]) -> dict:
    """Success rate over the executed (valid) trials, thesis 5.3: success = perfect or near;
    also over all trials (not executed ones count as failures). Each rate has its 95 % Wilson
    interval ``*_ci95`` = [low, high] (NaN where there are no trials to count)."""
    counts = Counter(t["outcome"] for t in trials)
    valid = sum(counts[o] for o in OUTCOMES + HOLD_OUTCOMES)
    success = counts["perfect"] + counts["near"]
    full = [t for t in trials if "placed_upright" in t]  # the full task's trials
    placed = sum(1 for t in full if t["placed_upright"] and t["outcome"] in ("perfect", "near"))
    # the whole task: a successful pour (an infeasible trial is none, whatever its grains) and the bottle put back
    task = sum(1 for t in full if t.get("task_success") and t["outcome"] in ("perfect", "near"))
    extra = {} if not full else {
        "placed_upright_of_successes": placed, "placed_upright_rate": placed / success if success else float("nan"),
        "placed_upright_ci95": list(wilson_interval(placed, success)),
        "task_success": task, "task_success_rate_all_trials": task / len(full),
        "task_success_all_trials_ci95": list(wilson_interval(task, len(full)))}
    extra.update(amount_summary(trials))
    return {
        "trials": len(trials),
        "valid_trials": valid,
        "infeasible": counts["infeasible"],
        "sim_faults": counts["sim_fault"],
        "success": success,
        "success_rate": success / valid if valid else float("nan"),
        "success_ci95": list(wilson_interval(success, valid)),
        "perfect_rate": counts["perfect"] / valid if valid else float("nan"),
        "perfect_ci95": list(wilson_interval(counts["perfect"], valid)),
        "near_rate": counts["near"] / valid if valid else float("nan"),
        "success_rate_all_trials": success / len(trials) if trials else float("nan"),
        "success_all_trials_ci95": list(wilson_interval(success, len(trials))),
        "counts": {o: counts[o] for o in OUTCOMES + (HOLD_OUTCOMES if full else ()) + NOT_EXECUTED},
        **extra,
    }


def amount_summary(trials: list[dict]) -> dict:
    """The amount asked (gym_pour's info["amount"]) over all trials: how many met it
    (within AMOUNT_TOLERANCE_SHARE of the content, under 10 % spilled; a trial not executed or
    faulted meets nothing), with its Wilson interval, and the median absolute error in grains over
    the graded trials. Empty without amount records."""
    graded = [t["amount"] for t in trials if t.get("amount")]
    if not graded:
        return {}
    met = sum(1 for t in trials if (t.get("amount") or {}).get("outcome") == "met" and t["outcome"] not in NOT_EXECUTED)
    errors = [abs(a["error_grains"]) for a in graded if a.get("outcome") != "sim_fault"]
    return {"amount_met": met, "amount_met_rate_all_trials": met / len(trials),
            "amount_met_all_trials_ci95": list(wilson_interval(met, len(trials))),
            "amount_median_abs_error_grains": float(statistics.median(errors)) if errors else float("nan")}


def per_configuration(trials: list[dict]) -> dict[str, dict]:
    by: dict[str, list[dict]] = {}
    for t in trials:
        by.setdefault(t["configuration"], []).append(t)
    return {name: summarize(ts) for name, ts in sorted(by.items())}


def table_5_3(trials: list[dict]) -> str:
    """Rows: bottle position; columns: cup position; each cell the share of
    perfect / near / fail / none over its trials, '*' where a trial was not executed."""
    cells = per_configuration(trials)
    if set(cells) == {TABLE_CONFIGURATION}:  # table placements: no grid cells, the outcomes of the placements drawn
        counts = cells[TABLE_CONFIGURATION]["counts"]
        lines = ["table placements: " + ", ".join(f"{o} {counts[o]}" for o in OUTCOMES)]
    else:
        lines = _grid_rows(cells)
    return "\n".join([*lines, _total_line(trials)])


def _grid_rows(cells: dict) -> list[str]:
    head = "bottle\\cup " + "".join(f"{p:^22s}" for p in POSITIONS)
    lines = [head, " " * 11 + "".join(f"{'P   N   F   0':^22s}" for _ in POSITIONS)]
    for b in POSITIONS:
        row = f"{b:11s}"
        for c in POSITIONS:
            s = cells.get(f"{b}->{c}")
            if s is None:
                row += f"{'':22s}"
                continue
            n = max(s["trials"], 1)
            shares = " ".join(f"{100 * s['counts'][o] / n:3.0f}" for o in OUTCOMES)
            star = "*" if s["infeasible"] or s["sim_faults"] else " "
            row += f"{shares + star:^22s}"
        lines.append(row)
    return lines


def _total_line(trials: list[dict]) -> str:
    total = summarize(trials)
    return (
        f"success {total['success']}/{total['valid_trials']} valid trials = {format_rate(total['success'], total['valid_trials'])} "
        f"(95 % Wilson interval; perfect {_pct(total['perfect_rate'])}, near {_pct(total['near_rate'])}); "
        f"{total['infeasible']} infeasible, {total['sim_faults']} simulation faults (marked *); "
        f"all trials {total['success']}/{total['trials']} = {format_rate(total['success'], total['trials'])}"
    )


def _pct(x: float) -> str:
    return "–" if x != x else f"{100 * x:.1f} %"


def write_report(trials: list[dict], output_dir, meta: dict) -> dict:
    """``report.json`` (trials, per-configuration and total summaries, provenance) and
    ``heatmap.png`` (success rate per cell) in ``output_dir``; returns the report."""
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    report = {"meta": meta, "summary": summarize(trials), "per_configuration": per_configuration(trials), "trials": trials}
    (output_dir / "report.json").write_text(json.dumps(report, indent=2, default=float))
    if {t["configuration"] for t in trials} == {TABLE_CONFIGURATION}:
        placement_map(trials, output_dir / "heatmap.png", title=meta.get("title", "success rate"))
    else:
        heatmap(trials, output_dir / "heatmap.png", title=meta.get("title", "success rate"))
    return report


def heatmap(trials: list[dict], path, title: str = "success rate") -> None:
    """Success rate per (bottle, cup) cell; the title is wrapped to the figure's width."""
    import textwrap

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    cells = per_configuration(trials)
    grid = np.full((len(POSITIONS), len(POSITIONS)), np.nan)
    for name, s in cells.items():
        b, c = split_configuration(name)
        if s["valid_trials"]:
            grid[POSITIONS.index(b), POSITIONS.index(c)] = s["success_rate"]
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    im = ax.imshow(grid, vmin=0, vmax=1, cmap="RdYlGn")
    ax.set_xticks(range(len(POSITIONS)), POSITIONS)
    ax.set_yticks(range(len(POSITIONS)), POSITIONS)
    ax.set_xlabel("cup position")
    ax.set_ylabel("bottle position")
    for name, s in cells.items():
        b, c = split_configuration(name)
        txt = "–" if not s["valid_trials"] else f"{100 * s['success_rate']:.0f}%"
        if s["infeasible"] or s["sim_faults"]:
            txt += "*"
        ax.text(POSITIONS.index(c), POSITIONS.index(b), txt, ha="center", va="center", fontsize=8)
    ax.set_title("\n".join(textwrap.wrap(title, 48)) or title, fontsize=10)
    fig.colorbar(im, ax=ax, fraction=0.046, label="success rate (executed trials)")
    fig.text(0.01, 0.01, "* trials not executed in the cell (infeasible or simulation fault); – no executed trial",
             fontsize=7, color="0.3")
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    fig.savefig(path, dpi=120)
    plt.close(fig)


def placement_map(trials: list[dict], path, title: str = "success rate") -> None:
    """Table placements seen from above: per trial an arrow from the bottle to the cup (m, world
    frame), green where it poured, red where it failed, grey where it did not run; the held-out corner
    (gym_pour.placement.HELD_OUT_REGION_M) drawn as a box."""
    import textwrap

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gym_pour.placement import HELD_OUT_REGION_M, TABLE_REGION_M

    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    for (x0, x1, y0, y1), style in ((TABLE_REGION_M, ":"), (HELD_OUT_REGION_M, "--")):
        ax.plot([y0, y1, y1, y0, y0], [x0, x0, x1, x1, x0], style, color="0.4", lw=1)
    for t in trials:
        where = t.get("placement")
        if where is None:
            continue
        (bx, by), (cx, cy) = where["bottle_xy_m"], where["cup_xy_m"]
        colour = "0.6" if t["outcome"] in NOT_EXECUTED else ("tab:green" if t["outcome"] in ("perfect", "near") else "tab:red")
        ax.annotate("", xy=(cy, cx), xytext=(by, bx), arrowprops={"arrowstyle": "->", "color": colour, "lw": 0.8})
        ax.plot(cy, cx, "o", ms=3, color=colour)
    ax.set_xlabel("y (m), the robot's left")
    ax.set_ylabel("x (m), away from the robot")
    ax.invert_xaxis()  # seen from behind the robot: its left on the left
    ax.set_aspect("equal")
    ax.set_title("\n".join(textwrap.wrap(title, 48)) or title, fontsize=10)
    fig.text(0.01, 0.01, "arrow: bottle -> cup; green poured, red failed, grey not run; dashed: the held-out corner",
             fontsize=7, color="0.3")
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    fig.savefig(path, dpi=120)
    plt.close(fig)
