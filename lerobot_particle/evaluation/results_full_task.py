"""The results page's section on the full task (registry splits of protocol "full"): the pour, the
bottle put back, the whole task and how the hold failed, beside the lifted protocol on the same seeds;
the full task's oracle (``full_task_oracle*.json``, benchmarks/bench_full_oracle.py) and its random
actions and physics speed (``full_task_sim_faults.json``, benchmarks/bench_sim_faults.py --protocol full)
when the runs folder has them."""

from __future__ import annotations

import json
from pathlib import Path

from .protocol import KINOVA_ROW2
from .registry import RESULT_ROWS
from .stats import format_rate

#: the benchmark files the section reads (``publish.archive_reports`` copies them), as glob patterns: the
#: oracle's, the random actions' (with the speed they measured) and speed-only runs (``--episodes 1``)
FULL_TASK_BENCHMARKS = ("full_task_oracle_*.json", "full_task_sim_faults_*.json", "physics_speed_*.json")


def benchmark_files(runs_dir: Path, pattern: str) -> list[Path]:
    """The files of one of FULL_TASK_BENCHMARKS' patterns in the runs folder, by name."""
    return sorted(Path(runs_dir).glob(pattern))


def _oracle_rows(runs_dir: Path) -> list[str]:
    rows = []
    for path in benchmark_files(runs_dir, FULL_TASK_BENCHMARKS[0]):
        data = json.loads(path.read_text())
        for arm, v in data["arms"].items():
            eps = v["episodes"]
            grid = [e for e in eps if arm != "kinova" or e["configuration"] in KINOVA_ROW2]
            ok = sum(e["task_success"] for e in grid)
            slip = max((e["hold"]["slip_deg"] for e in grid), default=0.0)
            failed = sorted({f"{e['configuration']} ({e['outcome']}{': ' + e['infeasible'] if e['infeasible'] else ''})"
                             for e in grid if not e["task_success"]})
            what = "row 2" if arm == "kinova" else "grid"
            rows.append(f"| {arm}, {what} | seeds {', '.join(map(str, data['seeds']))} | {format_rate(ok, len(grid))} "
                        f"({ok}/{len(grid)}) | {slip:.1f}° | {'; '.join(failed) or '–'} | `{data['commit']}`, "
                        f"{data['machine'].get('cpu', '')} |")
    if not rows:
        return []
    return ["\n**The full task's oracle** (`full_task_oracle_*.json`; the task: the pour a success and the bottle put "
            "back upright, never dropped; the Kinova's grid is row 2, as in the main job: it cannot grasp a bottle in "
            "row 1 from behind):\n", "| arm | seeds | task | largest slip | failed | commit, machine |",
            "| --- | --- | --- | --- | --- | --- |", *rows]


def _sim_fault_rows(runs_dir: Path) -> list[str]:
    faults = benchmark_files(runs_dir, FULL_TASK_BENCHMARKS[1])
    files = faults + benchmark_files(runs_dir, FULL_TASK_BENCHMARKS[2])
    rows, speeds = [], []
    for path in files:
        data = json.loads(path.read_text())
        a, protocol = data["args"], data["args"].get("protocol", "lifted")
        where = f"`{path.name}`, `{data['commit']}`, {data['machine'].get('cpu', '')}"
        for arm, v in data["arms"].items() if path in faults else ():
            s = v["summary"]
            rows.append(f"| {arm} | {s['sim_faults']} of {s['episodes']} ({a['steps']} actions each) | "
                        f"{s['episodes_with_wall_escape']} | {where} |")
        for arm, speed in data.get("speed", {}).items():
            speeds.append(f"| {arm} | {protocol} | {speed['x_real_time_wall']} ({', '.join(map(str, speed['runs_wall']))}) | "
                          f"{speed['sim_s']} | {where} |")
    out = []
    if rows:
        out += ["\n**Random arm and gripper actions** (the full task, uniform samples of the (8,) action space every "
                "0.1 s, 60 grains, seeds 0.., configuration = seed % 24; `benchmarks/bench_sim_faults.py --protocol full`):\n",
                "| arm | episodes with a simulation fault | with a grain through a wall (checked every 2 ms) | file, commit, machine |",
                "| --- | --- | --- | --- |", *rows]
    if speeds:
        out += ["\n**Physics speed** (one oracle episode A2->C2, 60 grains, no rendering, the controller included; "
                "simulated / wall time, the median of the runs; the full task's episode includes its reset):\n",
                "| arm | protocol | x real time (runs) | simulated s | file, commit, machine |",
                "| --- | --- | --- | --- | --- |", *speeds]
    return out


def full_task_section(reports: dict[str, dict], runs_dir=None) -> str:
    """The full task's rows (splits of protocol "full"): the pour, the bottle put back, the whole task,
    how the hold failed; beside each, the split it changes one thing of (``compare_with``: the lifted
    protocol's row, or the model's for the non-learned reference) on the same seeds."""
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
    extra = [] if runs_dir is None else _oracle_rows(Path(runs_dir)) + _sim_fault_rows(Path(runs_dir))
    if not rows and not extra:
        return ""
    return ("\n## The full task: grasp from the table, pour, put back\n\n"
            "The arm starts at home, the bottle stands free on the table; the policy chooses a grasp from the "
            "bottle's cloud (the first candidate whose previewed pick and pour the arm can follow), closes the "
            "gripper, plans pick, pour and place and executes them through the hand's "
            "pose measured after closing, sets the bottle down, releases it and backs out (docs/policy.md, "
            "docs/gym_pour.md). Pour: the grains as in every row (all trials). Put back upright: of the "
            "successful pours, the bottle standing within 10° of vertical on the table, released. Task: both, "
            "never dropped or knocked over. Dropped, knocked over, slipped: failed pours the hold explains. "
            "Slip: the bottle's turn in the hand, median / largest. Beside it, on the same trial seeds: the lifted "
            "protocol (the bottle starting in the hand), or for a reference row the model's full task.\n\n"
            "| split | pour, all trials | put back upright | task, all trials | dropped | knocked over | slipped "
            "| infeasible | slip | beside it, same seeds |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n"
            + "\n".join(rows) + "\n" + ("\n".join(extra) + "\n" if extra else ""))
