"""The results page's section on the full task (registry splits of protocol "full"): the pour, the
bottle put back, the whole task and how the hold failed, beside the lifted protocol on the same seeds."""

from __future__ import annotations

from .registry import RESULT_ROWS
from .stats import format_rate


def full_task_section(reports: dict[str, dict]) -> str:
    """The full task's rows (splits of protocol "full"): the pour, the bottle put back, the whole task,
    how the hold failed; beside each, its lifted counterpart (``compare_with``) on the same seeds."""
    rows = []
    for name, split in RESULT_ROWS.items():
        if split.protocol != "full" or name not in reports:
            continue
        report = reports[name]
        s, trials = report["summary"], report["trials"]
        counts = s["counts"]
        slips = sorted(t["hold"]["slip_deg"] for t in trials if t.get("hold") and t["hold"].get("grasped"))
        slip = f"{slips[len(slips) // 2]:.1f}° / {slips[-1]:.1f}°" if slips else "–"
        lifted = "–"
        for other in split.compare_with:
            if other in reports:
                seeds = {(t["configuration"], t["seed"]) for t in trials}
                same = [t for t in reports[other]["trials"] if (t["configuration"], t["seed"]) in seeds]
                ok = sum(t["outcome"] in ("perfect", "near") for t in same)
                lifted = f"{format_rate(ok, len(same))} ({ok}/{len(same)}, `{other}`)"
        task = s.get("task_success", 0)
        rows.append(f"| {split.label} | {format_rate(s["success"], s["trials"])} ({s["success"]}/{s["trials"]}) | "
                    f"{format_rate(s.get('placed_upright_of_successes', 0), s['success'])} "
                    f"({s.get('placed_upright_of_successes', 0)}/{s['success']}) | "
                    f"{format_rate(task, s['trials'])} ({task}/{s['trials']}) | {counts.get('dropped', 0)} | "
                    f"{counts.get('knocked_over', 0)} | {counts.get('slipped', 0)} | {s['infeasible']} | {slip} | {lifted} |")
    if not rows:
        return ""
    return ("\n## The full task: grasp from the table, pour, put back\n\n"
            "The arm starts at home, the bottle stands free on the table; the policy chooses a grasp from the "
            "bottle's cloud, closes the gripper, plans pick, pour and place and executes them through the hand's "
            "pose measured after closing, sets the bottle down, releases it and backs out (docs/policy.md, "
            "docs/gym_pour.md). Pour: the grains as in every row (all trials). Put back upright: of the "
            "successful pours, the bottle standing within 10° of vertical on the table, released. Task: both, "
            "never dropped or knocked over. Dropped, knocked over, slipped: failed pours the hold explains. "
            "Slip: the bottle's turn in the hand, median / largest. Lifted: the same trial seeds with the bottle "
            "starting in the hand.\n\n"
            "| split | pour, all trials | put back upright | task, all trials | dropped | knocked over | slipped "
            "| infeasible | slip | lifted, same seeds |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n"
            + "\n".join(rows) + "\n")
