"""``lerobot-particle results``: the results page, generated from grid-eval JSON reports.

Nothing on the page is typed by hand: each row reads a ``report.json`` written by
``lerobot-particle grid-eval`` (with its seed, machine and commit) and sets it beside the
thesis' real-robot figure.

Every success rate carries its 95 % Wilson score interval, computed from the report's counts
(so reports written before the intervals were stored read the same). Where the page compares
two variants (baseline vs. particle policy, an ablation or unseen object vs. the full pipeline
on the same configurations, the Kinova vs. the Franka), it calls a difference only where the
two intervals do not overlap (``stats.compare_rates``).
"""

from __future__ import annotations

import json
from pathlib import Path

from .errors import EvaluationError
from .report import NOT_EXECUTED, summarize, table_5_3
from .stats import compare_rates, format_rate

#: experiment folder name -> (what, thesis figure as a fraction or None, thesis reference)
EXPERIMENTS = {
    "franka_grid": ("Franka grid", 0.662, "Table 5.3: 51/77 = 66.2 %"),
    "franka_grid_seed7": ("Franka grid, seed 7 (never used for tuning)", 0.662, "Table 5.3: 51/77 = 66.2 %"),
    "kinova_row2": ("Kinova (no retraining), row-2 configurations", 0.625, "Table 5.7: 62.5 %"),
    "franka_row2": ("Franka, row-2 configurations", 0.542, "5.6: 54.2 %"),  # derived from franka_grid
    "ablation_full": ("ablation: full pipeline", 1.0, "Table 5.4: 8/8 (A1->C1, A2->C2)"),
    "ablation_no_rotation": ("ablation: no rotation correction", 0.875, "Table 5.4: 7/8 (A1->C1, A2->C2)"),
    "ablation_single": ("ablation: single inference", 0.75, "Table 5.4: 6/8 (A1->C1, A2->C2)"),
    "ablation_no_feasibility": ("ablation: no feasibility filter (the thesis' planner)", None, "–"),
    "cup_white": ("unseen white cup (8.5 cm)", 0.25, "Table 5.6: 25 %"),
    "cup_green": ("unseen green cup (8.5 cm, other shape)", 0.50, "Table 5.6: 50 %"),
    "cup_yellow": ("unseen yellow cup (7.2 cm)", 0.0, "Table 5.6: 0 %"),
    "bottle_tall": ("unseen bottle (24.5 cm, 2.8 cm opening)", 0.25, "Table 5.6: 2/8"),
    "random_order": ("ablation: random point order (5.3.1)", None, "5.3.1: erratic, not executable"),
    "off_grid": ("off the grid: objects within 10 cm of their grid points (demonstrations: 3 mm)", None, "–"),
    # the same checkpoint with the planner's clearances (hand out of the cup, elbow and wrist off the table:
    # feasibility_target_clearance_m=0.05, feasibility_floor_clearance_m=0.08; the default since then)
    "clearances_franka_grid": ("Franka grid, the planner's clearances (hand out of the cup, wrist off the table)", 0.662,
                               "Table 5.3: 51/77 = 66.2 %"),
    "clearances_kinova_row2": ("Kinova row 2, the planner's clearances", 0.625, "Table 5.7: 62.5 %"),
    "clearances_kinova_grid": ("Kinova, all configurations, the planner's clearances", None,
                               "– (the thesis ran row 2 only)"),
    "clearances_ur5e_grid": ("UR5e, the planner's clearances", None, "– (not in the thesis)"),
    # the main job's previous default, 8000 training steps (6000 since), the same data, seed and planner
    "steps8000_franka_grid": ("Franka grid, the 8000-step checkpoint (the previous default)", 0.662,
                              "Table 5.3: 51/77 = 66.2 %"),
    "steps8000_kinova_row2": ("Kinova row 2, the 8000-step checkpoint", 0.625, "Table 5.7: 62.5 %"),
    "steps8000_ur5e_grid": ("UR5e grid, the 8000-step checkpoint", None, "– (not in the thesis)"),
    # the main job on the demonstrations of the previous collect (one generator shared by all of them, in
    # turn; each demonstration has its own since), the same steps, seed and planner
    "shared_rng_franka_grid": ("Franka grid, the previous collect's demonstrations (one shared generator)", 0.662,
                               "Table 5.3: 51/77 = 66.2 %"),
    "shared_rng_kinova_row2": ("Kinova row 2, the previous collect's demonstrations", 0.625, "Table 5.7: 62.5 %"),
    "shared_rng_ur5e_grid": ("UR5e grid, the previous collect's demonstrations", None, "– (not in the thesis)"),
    # the same checkpoint and seeds without the pour-point correction (pour_point_correction=[]: the previous default)
    "ablation_no_pour_point": ("ablation: no pour-point correction (pour_point_correction=[])", 0.662,
                               "Table 5.3: 51/77 = 66.2 %"),
    "kinova_row2_no_pour_point": ("Kinova row 2, no pour-point correction", 0.625, "Table 5.7: 62.5 %"),
    "off_grid_no_pour_point": ("off the grid, no pour-point correction", None, "–"),
    "franka_grid_seed7_no_pour_point": ("Franka grid, seed 7, no pour-point correction", 0.662,
                                        "Table 5.3: 51/77 = 66.2 %"),
    "cup_yellow_no_pour_point": ("unseen yellow cup (7.2 cm), no pour-point correction", 0.0, "Table 5.6: 0 %"),
    "bottle_tall_no_pour_point": ("unseen bottle (24.5 cm, 2.8 cm opening), no pour-point correction", 0.25,
                                  "Table 5.6: 2/8"),
    "franka_free_spin": ("Franka grid, execution_free_spin (the generated spin about the bottle axis dropped)", None, "–"),
    "kinova_free_spin": ("Kinova row 2, execution_free_spin", None, "–"),
    # the main job trained on demonstrations at continuous placements (pipeline --position-jitter 0.10)
    "continuous_franka_grid": ("Franka grid, trained on continuous placements", 0.662, "Table 5.3: 51/77 = 66.2 %"),
    "continuous_off_grid": ("off the grid, trained on continuous placements", None, "–"),
    # the default model against the thesis' choices it replaced, same checkpoint or same data and seeds
    "points_franka_grid": ("Franka grid, the thesis' free-point model (trajectory_representation=points)", 0.662,
                           "Table 5.3: 51/77 = 66.2 %"),
    "points_kinova_row2": ("Kinova row 2, the thesis' free-point model", 0.625, "Table 5.7: 62.5 %"),
    "thesis_correction_franka_grid": ("Franka grid, the thesis' rotation correction (correction_target=mean)", 0.662,
                                      "Table 5.3: 51/77 = 66.2 %"),
    "no_smoothing_franka_grid": ("Franka grid, no execution smoothing (execution_smoothing_window=0)", None, "–"),
    "points_off_grid": ("off the grid, the thesis' free-point model", None, "–"),
    "knots_franka_grid": ("Franka grid, the rigid model through 20 knots in time (sample_knots=20)", 0.662,
                          "Table 5.3: 51/77 = 66.2 %"),
    "knots_no_smoothing_franka_grid": ("Franka grid, sample_knots=20 and no execution smoothing", None, "–"),
    # one checkpoint on every arm; the planner variants that use the bottle's free spin and keep the arm off the table
    "kinova_grid": ("Kinova (no retraining), all configurations", None, "– (the thesis ran row 2 only)"),
    "ur5e_grid": ("UR5e, 6 joints (no retraining)", None, "– (not in the thesis)"),
    "franka_grid_free_spin": ("Franka grid, feasibility_free_spin (the bottle's spin free at every IK step)", 0.662,
                              "Table 5.3: 51/77 = 66.2 %"),
    "kinova_row2_free_spin": ("Kinova row 2, feasibility_free_spin", 0.625, "Table 5.7: 62.5 %"),
    "ur5e_grid_free_spin": ("UR5e, feasibility_free_spin", None, "–"),
    "ur5e_grid_floor": ("UR5e, feasibility_floor_clearance_m=0.08 (elbow and wrist kept above the table)", None, "–"),
    "kinova_row2_tool_axis": ("Kinova row 2, feasibility_spin_axis=tool", 0.625, "Table 5.7: 62.5 %"),
    "kinova_row2_floor": ("Kinova row 2, feasibility_floor_clearance_m=0.08", 0.625, "Table 5.7: 62.5 %"),
    "franka_grid_floor": ("Franka grid, feasibility_floor_clearance_m=0.08", 0.662, "Table 5.3: 51/77 = 66.2 %"),
    "kinova_row2_free_spin_tool_axis": ("Kinova row 2, feasibility_free_spin about the tool's axis", 0.625,
                                        "Table 5.7: 62.5 %"),
    # what limits the learned motion, one change at a time against the main job: 4x the demonstrations
    # at continuous placements for the same 8000 steps (pipeline --demos 200 --position-jitter 0.10),
    # and the cup frame's origin on the cup's axis (--cup-centre axis)
    "data200_franka_grid": ("Franka grid, trained on 200 demonstrations at continuous placements", 0.662,
                            "Table 5.3: 51/77 = 66.2 %"),
    "data200_off_grid": ("off the grid, trained on 200 demonstrations at continuous placements", None, "–"),
    "axis_franka_grid": ("Franka grid, cup frame on the cup's axis (cup_centre=axis), the main job's data", 0.662,
                         "Table 5.3: 51/77 = 66.2 %"),
    "axis_kinova_row2": ("Kinova row 2, cup frame on the cup's axis (cup_centre=axis), the main job's data", 0.625,
                         "Table 5.7: 62.5 %"),
    "axis_ur5e_grid": ("UR5e, cup frame on the cup's axis (cup_centre=axis), the main job's data", None, "–"),
    # the generated rigid motion turning about the bottle's axis instead of its visible centroid
    # (--policy.rigid_reference=axis), on top of the cup's-axis frame; the main job's default
    "axisref_franka_grid": ("Franka grid, motion about the bottle's axis (rigid_reference=axis) and cup frame on "
                            "the cup's axis, the main job's data", 0.662, "Table 5.3: 51/77 = 66.2 %"),
    "axisref_kinova_row2": ("Kinova row 2, motion about the bottle's axis and cup frame on the cup's axis, the main "
                            "job's data", 0.625, "Table 5.7: 62.5 %"),
    "axisref_off_grid": ("off the grid, motion about the bottle's axis and cup frame on the cup's axis, the main "
                         "job's data", None, "–"),
    "axisref_ur5e_grid": ("UR5e, motion about the bottle's axis and cup frame on the cup's axis, the main job's "
                          "data", None, "–"),
    # both data changes together: 200 demonstrations at continuous placements in the cup's-axis frame
    "both_franka_grid": ("Franka grid, 200 demonstrations at continuous placements, cup frame on the cup's axis",
                         0.662, "Table 5.3: 51/77 = 66.2 %"),
    "both_off_grid": ("off the grid, 200 demonstrations at continuous placements, cup frame on the cup's axis",
                      None, "–"),
    "axisref_kinova_grid": ("Kinova, all 24 configurations, motion about the bottle's axis and cup frame on the "
                            "cup's axis, the main job's data", None, "–"),
    # the UR5e mounted 0.30 m (not 0.15 m) behind the Franka's base, the axisref checkpoint unchanged
    "ur030_ur5e_grid": ("UR5e mounted at x = -0.30 m, motion about the bottle's axis and cup frame on the cup's axis, "
                        "the main job's data", None, "–"),
    # and with the planner keeping the hand clear of the cup (feasibility_target_clearance_m), and the
    # elbow and wrist clear of the table too (feasibility_floor_clearance_m)
    "urclear_ur5e_grid": ("UR5e mounted at x = -0.30 m, feasibility_target_clearance_m=0.05 (hand kept out of the "
                          "cup), the axisref checkpoint", None, "–"),
    "urboth_ur5e_grid": ("UR5e mounted at x = -0.30 m, feasibility_target_clearance_m=0.05 and "
                         "feasibility_floor_clearance_m=0.08, the axisref checkpoint", None, "–"),
    # the same two planner flags on the other arms (the same checkpoint): do they cost the Franka or the Kinova?
    "clear3_franka_grid": ("Franka grid, feasibility_target_clearance_m=0.05 and feasibility_floor_clearance_m=0.08, "
                           "the axisref checkpoint", 0.662, "Table 5.3: 51/77 = 66.2 %"),
    "clear3_kinova_row2": ("Kinova row 2, feasibility_target_clearance_m=0.05 and feasibility_floor_clearance_m=0.08, "
                           "the axisref checkpoint", 0.625, "Table 5.7: 62.5 %"),
    # the motion about the point on the bottle's axis halfway between the cloud's ends
    # (--policy.rigid_reference=axis_middle), the main job's data
    "axismid_franka_grid": ("Franka grid, motion about the middle of the bottle's axis (rigid_reference=axis_middle) "
                            "and cup frame on the cup's axis, the main job's data", 0.662, "Table 5.3: 51/77 = 66.2 %"),
    # 200 demonstrations at continuous placements with the motion about the bottle's axis
    "bothref_franka_grid": ("Franka grid, 200 demonstrations at continuous placements, motion about the bottle's "
                            "axis, cup frame on the cup's axis", 0.662, "Table 5.3: 51/77 = 66.2 %"),
    "bothref_off_grid": ("off the grid, 200 demonstrations at continuous placements, motion about the bottle's axis, "
                         "cup frame on the cup's axis", None, "–"),
}


#: visual-baseline split -> (what, thesis baseline, thesis particle policy, thesis reference)
VISUAL_SPLITS = {
    "subset": ("A->B, A->C, B->C subset (12 configurations)", 0.594, 0.722, "Table 5.5 / 5.4: 59.4 % vs 72.2 %"),
    "cup_white": ("unseen white cup", 0.0, 0.25, "Table 5.6"),
    "cup_green": ("unseen green cup", 0.0, 0.50, "Table 5.6"),
    "cup_yellow": ("unseen yellow cup", 0.0, 0.0, "Table 5.6"),
    "bottle_tall": ("unseen bottle", None, 0.25, "Table 5.6 (baseline not run: fixed fingertips)"),
    "table_dark": ("appearance: dark table", None, None, "–"),
    "table_texture": ("appearance: textured table", None, None, "–"),
    "background": ("appearance: backdrop changed", 0.0, None, "5.5: curtain removed, baseline fails completely"),
    "lighting": ("appearance: other lighting", None, None, "–"),
}


def _visual_section(runs_dir: Path) -> str:
    """Thesis 5.4-5.5: the visual baseline beside the particle policy, same splits and seeds."""
    rows = []
    for split, (what, thesis_base, thesis_ours, ref) in VISUAL_SPLITS.items():
        reports = {}
        for name in ("baseline", "particle"):
            path = runs_dir / f"visual_{split}" / name / "report.json"
            if path.is_file():
                reports[name] = json.loads(path.read_text())
        if not reports:
            continue
        cells = []
        for name in ("baseline", "particle"):
            r = reports.get(name)
            if r is None:
                cells += ["–", "–"]
                continue
            s = r["summary"]
            cells += [_valid(s), f"{format_rate(s['success'], s['trials'])} ({s['infeasible']} inf.)"]
        if len(reports) == 2:
            b, p = reports["baseline"]["summary"], reports["particle"]["summary"]
            verdict = _verdict("particle", p["success"], p["valid_trials"], b["success"], b["valid_trials"])
        else:
            verdict = "–"
        meta = next(iter(reports.values()))["meta"]
        commits = ", ".join(f"`{c}`" for c in dict.fromkeys(r["meta"].get("commit") for r in reports.values()))
        base_meta = reports.get("baseline", {}).get("meta", {})
        overrides = ", ".join(f"{k}={v}" for k, v in base_meta.get("policy_overrides", {}).items())
        base_type = base_meta.get("policy_type", "–") + (f" ({overrides})" if overrides else "")
        wall = " / ".join(_minutes(reports.get(name)) for name in ("baseline", "particle"))
        rows.append(f"| {what} | {base_type} | {' | '.join(cells)} | {verdict} | {_pct(thesis_base)} | {_pct(thesis_ours)} | "
                    f"{ref} | {meta.get('seed')} | {commits} | {wall} |")
    if not rows:
        return ""
    return ("\n## Visual baseline vs. particle policy (thesis 5.4, 5.5)\n\n"
            "Same configurations, seeds and grading for both; the baseline is closed loop (images every step), the "
            "particle policy plans once. 'all trials' counts infeasible trials as failures. 'particle vs. baseline' "
            "compares the success over valid trials: a difference only where the 95 % intervals do not overlap; wall: "
            "minutes of each evaluation (its report's `wall_s`).\n\n"
            "| split | baseline | baseline success (valid) | baseline success (all trials) | particle success (valid) | "
            "particle success (all trials) | particle vs. baseline | thesis baseline | thesis particle | thesis reference | "
            "seed | commit | wall baseline / particle (min) |\n"
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n" + "\n".join(rows) + "\n")


def _minutes(report: dict | None) -> str:
    """A report's evaluation wall time in minutes, or "–" (no report, or one written before ``wall_s``)."""
    wall = (report or {}).get("meta", {}).get("wall_s")
    return "–" if wall is None else f"{wall / 60:.1f}"


#: closed-loop split -> (what, the issue's target for the closed loop's success over all trials)
LOOP_SPLITS = {
    "main": ("main grid, 24 configurations x 4", None),
    "cup_shift": ("cup shifted 5 cm at tilt onset, 12 x 4", 0.80),
    "grasp_slip": ("bottle slips 1.5 cm / 10 deg mid-transport (step 5), 12 x 4", 0.80),
    "first_frame_noise": ("first frame 5x noisier, 12 x 4", 0.80),
    "cup_yellow": ("unseen yellow cup (7.2 cm), 12 x 4", 0.70),
    "bottle_tall": ("unseen tall bottle, 12 x 4", 0.70),
}


def _closed_loop_row(what: str, reports: dict[str, dict], target) -> str:
    cells = []
    for mode in ("open", "closed"):
        r = reports.get(mode)
        cells += ["–", "–"] if r is None else [_all(r["summary"]), str(r["summary"]["infeasible"])]
    verdict = "–"
    if len(reports) == 2:
        o, c = reports["open"]["summary"], reports["closed"]["summary"]
        verdict = _verdict("closed", c["success"], c["trials"], o["success"], o["trials"])
    hz = reports.get("closed", {}).get("meta", {}).get("policy_overrides", {}).get("replan_hz", "–")
    wall = " / ".join(_minutes(reports.get(mode)) for mode in ("open", "closed"))
    commits = ", ".join(f"`{c}`" for c in dict.fromkeys(r["meta"].get("commit") for r in reports.values()))
    seed = next(iter(reports.values()))["meta"].get("seed")
    return f"| {what} | {' | '.join(cells)} | {verdict} | {_pct(target)} | {hz} | {wall} | {seed} | {commits} |"


def _closed_loop_section(runs_dir: Path) -> str:
    """Open loop (the thesis) and closed loop on the same splits and seeds (``closed-loop-eval``)."""
    rows, found = [], {}
    for split, (what, target) in LOOP_SPLITS.items():
        reports = {m: json.loads(p.read_text()) for m in ("open", "closed")
                   if (p := runs_dir / f"loop_{split}" / m / "report.json").is_file()}
        if reports:
            found[split] = reports
            rows.append(_closed_loop_row(what, reports, target))
    if not rows:
        return ""
    subset = next((r for split, r in found.items() if split != "main"), None)
    if "main" in found and subset:  # the perturbed splits' own configurations, unperturbed: same trial seeds
        configs = {t["configuration"] for r in subset.values() for t in r["trials"]}
        unperturbed = {}
        for mode, r in found["main"].items():
            trials = [t for t in r["trials"] if t["configuration"] in configs]
            unperturbed[mode] = {"summary": summarize(trials), "meta": {k: v for k, v in r["meta"].items() if k != "wall_s"}}
        if len(configs) < len({t["configuration"] for r in found["main"].values() for t in r["trials"]}):
            rows.insert(1, _closed_loop_row(f"unperturbed, the same {len(configs)} configurations x 4 (from the main grid)",
                                            unperturbed, None))
    return ("\n## Closed loop vs. open loop (beyond the thesis, its 6.3)\n\n"
            "The same checkpoint and seeds, Franka; both plan once from the first frame; open loop then executes the plan "
            "blind (the thesis), closed loop reads the clouds at `replan_hz` and moves the rest of the plan with the cup "
            "as it is observed (`--policy.replan_hz`, docs/policy.md). Success over all trials, infeasible ones counted "
            "as failures; 'closed vs. open': a difference only where the 95 % intervals do not overlap; wall: minutes "
            "of each grid-eval run as it ran (its worker processes and the machine's load differ between rows: each "
            "report's meta says). Produced by `lerobot-particle closed-loop-eval`.\n\n"
            "| split | open loop | infeasible | closed loop | infeasible | closed vs. open | target (closed) | replan_hz | "
            "wall open / closed (min) | seed | commit |\n"
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n" + "\n".join(rows) + "\n")


def _grid_size(trials: list[dict]) -> str:
    """'24 configurations x 4' (trials per configuration; a range where they differ)."""
    per: dict[str, int] = {}
    for t in trials:
        per[t["configuration"]] = per.get(t["configuration"], 0) + 1
    lo, hi = min(per.values(), default=0), max(per.values(), default=0)
    return f"{len(per)} configurations x {lo if lo == hi else f'{lo}-{hi}'}"


def _privileged_section(runs_dir: Path) -> str:
    """The privileged-state baseline (robot demonstrations, true object poses + arm state, no
    images) beside the particle policy and the visual baseline on the same split and seeds."""
    rows = []
    for split, (what, *_rest) in VISUAL_SPLITS.items():
        path = runs_dir / f"visual_{split}" / "privileged" / "report.json"
        if not path.is_file():
            continue
        priv = json.loads(path.read_text())
        cells = [_all(priv["summary"]), str(priv["summary"]["infeasible"])]
        for other in ("particle", "baseline"):
            # the same trials: this split's report of that policy, or (particle) the main grid's matching trials
            sources = [runs_dir / f"visual_{split}" / other / "report.json"]
            if other == "particle" and split == "subset":
                sources.append(runs_dir / "franka_grid" / "report.json")
            matched = None
            for source in sources:
                if source.is_file() and (matched := _matched(json.loads(source.read_text()), priv)) is not None:
                    break
            if matched is None:
                cells += ["–", "no report on the same seeds"]
                continue
            r = summarize(matched)
            cells += [_all(r), _verdict("privileged", priv["summary"]["success"], priv["summary"]["trials"],
                                        r["success"], r["trials"])]
        meta = priv["meta"]
        rows.append(f"| {what} | {' | '.join(cells)} | {meta.get('seed')} | `{meta.get('commit')}` | {_minutes(priv)} |")
    if not rows:
        return ""
    return ("\n## Privileged-state baseline\n\n"
            "LeRobot's `diffusion` policy trained on the same 50 robot demonstrations as the visual baseline, seeing only "
            "the objects' true poses and the arm state (`observation.environment_state`, `observation.state`; "
            "`make baseline-privileged`): what robot data alone gives with perfect perception. Success over all "
            "trials; a comparison is made only on the same trial seeds; wall: minutes of its evaluation.\n\n"
            "| split | privileged | infeasible | particle | privileged vs. particle | visual baseline | "
            "privileged vs. visual | seed | commit | wall (min) |\n"
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n" + "\n".join(rows) + "\n")


#: reports whose trials carry pour offsets, in the order the page shows them
POUR_OFFSET_SOURCES = {"human_pours": "scripted human (the training data's demonstrator)",
                       "franka_grid": "Franka grid",
                       "ablation_no_pour_point": "Franka grid, no pour-point correction",
                       "franka_grid_seed7": "Franka grid, seed 7",
                       "franka_grid_seed7_no_pour_point": "Franka grid, seed 7, no pour-point correction",
                       "kinova_row2": "Kinova, row 2", "kinova_row2_no_pour_point": "Kinova, row 2, no pour-point correction",
                       "franka_free_spin": "Franka grid, execution_free_spin",
                       "kinova_free_spin": "Kinova, row 2, execution_free_spin", "off_grid": "off the grid (Franka)",
                       "off_grid_no_pour_point": "off the grid (Franka), no pour-point correction",
                       "continuous_off_grid": "off the grid, trained on continuous placements",
                       "points_franka_grid": "Franka grid, the thesis' free-point model",
                       "points_off_grid": "off the grid, the thesis' free-point model",
                       "thesis_correction_franka_grid": "Franka grid, the thesis' rotation correction",
                       "knots_franka_grid": "Franka grid, sample_knots=20",
                       "kinova_grid": "Kinova, all configurations", "ur5e_grid": "UR5e grid",
                       "clearances_franka_grid": "Franka grid, the planner's clearances",
                       "clearances_kinova_grid": "Kinova, all configurations, the planner's clearances",
                       "clearances_ur5e_grid": "UR5e grid, the planner's clearances",
                       "franka_grid_free_spin": "Franka grid, feasibility_free_spin",
                       "kinova_row2_free_spin": "Kinova, row 2, feasibility_free_spin",
                       "ur5e_grid_free_spin": "UR5e grid, feasibility_free_spin"}


def _cm(q: dict | None, degrees: bool = False) -> str:
    """'median [q25 – q75]' in cm (or degrees)."""
    if q is None:
        return "–"
    k = 1.0 if degrees else 100.0
    return f"{k * q['median']:.1f} [{k * q['q25']:.1f} – {k * q['q75']:.1f}]"


def _pour_offset_section(runs_dir: Path) -> str:
    """Where the opening was at the deepest tilt (gym_pour.pour_geometry): the human
    demonstrations, the plans (the bottle where the plan meant it to go) and the arms."""
    from .pour_offsets import offset_summary

    rows = []
    for name, what in POUR_OFFSET_SOURCES.items():
        path = runs_dir / name / "report.json"
        if not path.is_file():
            continue
        report = json.loads(path.read_text())
        meta = report["meta"]
        kinds = [("pour_geometry", "demonstrated" if name == "human_pours" else "executed")]
        if name != "human_pours":
            kinds.append(("plan_pour_geometry", "planned"))
        for key, kind in kinds:
            # executed: the trials the arm executed (an infeasible one stopped before it poured)
            trials = [t for t in report["trials"] if kind != "executed" or t.get("outcome") not in NOT_EXECUTED]
            summary = offset_summary(trials, key)
            if summary is None:
                continue
            for part, suffix in (("all", ""), ("success", " (successes)"), ("failure", " (failures)")):
                s = summary[part]
                if not s["n"] or (part != "all" and kind != "executed"):
                    continue
                rows.append(f"| {what}, {kind}{suffix} "
                            f"| {s['n']} | {_cm(s['tilt_deg'], degrees=True)} | {_cm(s['above_rim_m'])} | "
                            f"{_cm(s['along_pour_m'])} | {_cm(s['toward_robot_m'])} | {_cm(s['lateral_m'])} | "
                            f"{_cm(s['radial_m'])} | {meta.get('seed')} | `{meta.get('commit')}` |")
    if not rows:
        return ""
    return ("\n## Where the opening pours\n\n"
            "The bottle opening's offset from the cup's rim centre at the deepest tilt of each trial "
            "(`info[\"pour_geometry\"]`, docs/gym_pour.md), median [quartiles] in cm: *demonstrated* by the scripted "
            "human of the training data (`lerobot-particle human-eval`, the same grid and trial seeds), *planned* (the "
            "plan's displacements applied to the observed start: where the plan means the bottle to go) and *executed* "
            "by the arm (its executed trials, split by success). Along the pour: < 0 short of the cup's axis, on the bottle's "
            "side.\n\n"
            "| source | trials | tilt (°) | above the rim | along the pour | toward the robot | lateral | from the axis "
            "| seed | commit |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n" + "\n".join(rows) + "\n")


def _valid(s: dict) -> str:
    """Success over the executed trials with its 95 % interval and counts."""
    return f"{format_rate(s['success'], s['valid_trials'])} ({s['success']}/{s['valid_trials']})"


def _all(s: dict) -> str:
    """Success over every trial, infeasible ones counted as failures."""
    return f"{format_rate(s['success'], s['trials'])} ({s['success']}/{s['trials']})"


def _verdict(name: str, k_a: int, n_a: int, k_b: int, n_b: int) -> str:
    """'<name> higher' / '<name> lower' where the 95 % intervals do not overlap, else no clear difference."""
    result = compare_rates(k_a, n_a, k_b, n_b)
    return f"{name} {result}" if result in ("higher", "lower") else result


def _pct(x) -> str:
    return "–" if x is None or x != x else f"{100 * x:.1f} %"


#: Variant -> the experiments it may be compared with, in order of preference: the first whose
#: trials include all of the variant's (the same configurations and trial seeds).
COMPARISONS = {
    **{name: ("ablation_full", "franka_grid")
       for name in ("ablation_no_rotation", "ablation_single", "ablation_no_feasibility", "random_order",
                    "cup_white", "cup_green", "cup_yellow", "bottle_tall", "off_grid")},
    "kinova_row2": ("franka_row2",),
    "ablation_no_pour_point": ("franka_grid",),
    "steps8000_franka_grid": ("franka_grid",),
    "steps8000_kinova_row2": ("kinova_row2",),
    "steps8000_ur5e_grid": ("ur5e_grid",),
    "shared_rng_franka_grid": ("franka_grid",),
    "shared_rng_kinova_row2": ("kinova_row2",),
    "shared_rng_ur5e_grid": ("ur5e_grid",),
    "clearances_franka_grid": ("franka_grid",),
    "clearances_kinova_row2": ("kinova_row2",),
    "clearances_ur5e_grid": ("ur5e_grid",),
    "kinova_row2_no_pour_point": ("kinova_row2",),
    "off_grid_no_pour_point": ("off_grid",),
    "franka_grid_seed7_no_pour_point": ("franka_grid_seed7",),
    "cup_yellow_no_pour_point": ("cup_yellow",),
    "bottle_tall_no_pour_point": ("bottle_tall",),
    "franka_free_spin": ("franka_grid",),
    "kinova_free_spin": ("kinova_row2",),
    "continuous_franka_grid": ("franka_grid",),
    "continuous_off_grid": ("off_grid",),
    **{name: ("franka_grid",) for name in ("points_franka_grid", "thesis_correction_franka_grid", "no_smoothing_franka_grid",
                                           "knots_franka_grid")},
    "knots_no_smoothing_franka_grid": ("knots_franka_grid", "no_smoothing_franka_grid"),
    "points_kinova_row2": ("kinova_row2",),
    "franka_grid_free_spin": ("franka_grid",),
    "kinova_row2_free_spin": ("kinova_row2",),
    "ur5e_grid_free_spin": ("ur5e_grid",),
    "ur5e_grid_floor": ("ur5e_grid",),
    "kinova_row2_tool_axis": ("kinova_row2",),
    "kinova_row2_floor": ("kinova_row2",),
    "franka_grid_floor": ("franka_grid",),
    "kinova_row2_free_spin_tool_axis": ("kinova_row2_free_spin", "kinova_row2"),
    "ur5e_grid": ("franka_grid",),
    "kinova_grid": ("franka_grid",),
    "points_off_grid": ("off_grid",),
    "data200_franka_grid": ("franka_grid",),
    # off the grid against on the grid for the same model: how far it generalises between the grid points
    "data200_off_grid": ("data200_franka_grid",),
    "axis_franka_grid": ("franka_grid",),
    "axis_kinova_row2": ("kinova_row2",),
    "axis_ur5e_grid": ("ur5e_grid",),
    "axisref_franka_grid": ("axis_franka_grid",),
    "axisref_kinova_row2": ("axis_kinova_row2",),
    "axisref_off_grid": ("axisref_franka_grid",),
    "axisref_ur5e_grid": ("axis_ur5e_grid",),
    "both_franka_grid": ("axis_franka_grid", "data200_franka_grid"),
    "both_off_grid": ("both_franka_grid",),
    "axisref_kinova_grid": ("axisref_franka_grid",),
    "ur030_ur5e_grid": ("axisref_ur5e_grid",),
    "urclear_ur5e_grid": ("ur030_ur5e_grid",),
    "urboth_ur5e_grid": ("urclear_ur5e_grid", "ur030_ur5e_grid"),
    "clear3_franka_grid": ("axisref_franka_grid",),
    "clear3_kinova_row2": ("axisref_kinova_row2",),
    "axismid_franka_grid": ("axisref_franka_grid",),
    "bothref_franka_grid": ("axisref_franka_grid", "both_franka_grid"),
    "bothref_off_grid": ("bothref_franka_grid", "axisref_off_grid"),
}


def _matched(reference: dict, variant: dict) -> list[dict] | None:
    """The reference's trials with the variant's (configuration, seed) pairs: the same trials, as a
    trial's seed is fixed by its configuration and index (``seeds.trial_seed``); None if it lacks any."""
    cells = {(t["configuration"], t["seed"]) for t in variant["trials"]}
    picked = [t for t in reference["trials"] if (t["configuration"], t["seed"]) in cells]
    return picked if len(picked) == len(cells) else None


def _differences_section(reports: dict[str, dict]) -> str:
    """Each variant beside its reference on the same trials; a difference only where the 95 %
    intervals do not overlap."""
    rows = []
    for variant, references in COMPARISONS.items():
        if variant not in reports:
            continue
        for reference in references:
            if reference in reports and (trials := _matched(reports[reference], reports[variant])) is not None:
                break
        else:
            continue
        a, b = reports[variant]["summary"], summarize(trials)
        subset = "" if len(trials) == len(reports[reference]["trials"]) else f" (its {len(trials)} matching trials)"
        rows.append(f"| {EXPERIMENTS[variant][0]} | {EXPERIMENTS[reference][0]}{subset} | {_valid(a)} | {_valid(b)} | "
                    f"{compare_rates(a['success'], a['valid_trials'], b['success'], b['valid_trials'])} | "
                    f"{_all(a)} | {_all(b)} | {compare_rates(a['success'], a['trials'], b['success'], b['trials'])} |")
    if not rows:
        return ""
    return ("\n## Differences (95 % Wilson intervals)\n\n"
            "Each variant against the experiment it changes one thing of, on the same configurations and trial "
            "seeds: success over valid (executed) trials, then over all trials (infeasible ones count as failures, "
            "which is where a planner without the feasibility filter loses); 'higher' or 'lower' only where the two "
            "intervals do not overlap (a conservative test: with a few trials per variant most differences are not "
            "resolved).\n\n"
            "| variant | reference | variant success | reference success | variant vs. reference | variant, all trials | "
            "reference, all trials | variant vs. reference, all trials |\n"
            "| --- | --- | --- | --- | --- | --- | --- | --- |\n" + "\n".join(rows) + "\n")


#: Thesis Table 5.1 (single sample, baseline model) and Table 5.2 (with Mahalanobis selection).
THESIS_VALIDATION = {"endpoint_error_m": (0.0740, 0.0844), "trajectory_length_error_m": (0.0640, 0.0395),
                     "centroid_trajectory_error_m": (0.0050, 0.0052), "chamfer_distance_m": (0.0396, 0.0447),
                     "mahalanobis_sq": (5.2226, 1.8902)}


#: a second validation shown when ``<runs>/<folder>/validation.json`` exists: folder -> its heading
OTHER_VALIDATIONS = {"steps8000_validation": "the 8000-step checkpoint (the previous default), the same data, "
                                             "held-out split and seed",
                     "shared_rng_validation": "the previous collect's demonstrations (one generator shared by all "
                                              "of them), the same steps and seed, its own held-out split",
                     "points_validation": "the thesis' free-point model (trajectory_representation=points), same data "
                                          "and seed",
                     "knots_validation": "the rigid model through 20 knots in time (sample_knots=20), same data and "
                                         "seed",
                     "data200_validation_main_split": "trained on 200 demonstrations at continuous placements, on the "
                                                      "main job's held-out demonstrations",
                     "data200_validation": "trained on 200 demonstrations at continuous placements, on its own "
                                           "held-out demonstrations (continuous placements)",
                     "axis_validation": "cup frame on the cup's axis (cup_centre=axis), the main job's data and "
                                        "held-out split",
                     "axisref_validation": "motion about the bottle's axis (rigid_reference=axis) and cup frame on the "
                                           "cup's axis, the main job's data and held-out split",
                     "both_validation_main_split": "200 demonstrations at continuous placements, cup frame on the "
                                                   "cup's axis, on the main job's held-out demonstrations",
                     "axismid_validation": "motion about the middle of the bottle's axis (rigid_reference=axis_middle) "
                                           "and cup frame on the cup's axis, the main job's data and held-out split",
                     "bothref_validation": "200 demonstrations at continuous placements, motion about the bottle's "
                                           "axis, cup frame on the cup's axis, on its own held-out demonstrations "
                                           "(continuous placements)",
                     "bothref_validation_main_split": "200 demonstrations at continuous placements, motion about the "
                                                      "bottle's axis, cup frame on the cup's axis, on the main job's "
                                                      "held-out demonstrations"}


def _validation_section(path: Path | None, what: str = "") -> str:
    """Table 5.1 / 5.2 analogue from a ``validate`` run's ``validation.json``, the thesis beside it."""
    if path is None or not path.is_file():
        return ""
    v = json.loads(path.read_text())
    meta, variants = v.get("meta", {}), v.get("variants", [])
    heading = "Validation (thesis 5.1, Tables 5.1 / 5.2)" + (f": {what}" if what else "")
    lines = [f"\n## {heading}\n\n`{path}`: {v.get('count')} held-out samples, "
             f"M = {v.get('num_candidates')}, seed {meta.get('seed')}, {meta.get('machine')}, commit `{meta.get('commit')}`. "
             "Thesis: 9 held-out pours, real data.\n",
             "| metric | " + " | ".join(variants) + " | thesis single | thesis selected |",
             "| --- |" + " --- |" * (len(variants) + 2)]
    for key, (single, selected) in THESIS_VALIDATION.items():
        vals = " | ".join(f"{v['mean'][var].get(key, float('nan')):.4f}" for var in variants)
        lines.append(f"| {key} | {vals} | {single:.4f} | {selected:.4f} |")
    for key in ("median_step_rotation_deg", "peak_step_rotation_deg"):  # beyond the thesis: not in its tables
        if all(key in v["mean"][var] for var in variants):
            lines.append(f"| {key} (unsmoothed poses) | " + " | ".join(f"{v['mean'][var][key]:.4f}" for var in variants)
                         + " | – | – |")
    for key, what in (("demonstration_mahalanobis_sq", "mahalanobis_sq"),
                      ("demonstration_peak_step_rotation_deg", "peak_step_rotation_deg")):
        floor = v.get(key)
        if floor is not None:
            lines.append(f"| {what} of the held-out demonstrations themselves (the floor) | {floor:.4f} |"
                         + " |" * (len(variants) + 1))
    lines.append("")
    if "nearest_demonstration" in variants:
        lines += ["nearest_demonstration is not the policy's: the nearest training demonstration of the same action, "
                  "its motion applied to the held-out start. It scores what a perfect sampler of the demonstrations "
                  "would (another draw of the demonstrator at nearly the same placement).", ""]
    for key, fmt in (("mahalanobis_sq", ".1f"), ("endpoint_error_m", ".3f"), ("centroid_trajectory_error_m", ".3f")):
        lines += [f"Per action, {key} ({' → '.join(variants)}): " + "; ".join(
            f"{a} " + " → ".join(f"{b['mean'][var].get(key, float('nan')):{fmt}}" for var in variants)
            for a, b in v.get("by_action", {}).items()), ""]
    return "\n".join(lines) + "\n"


def build_results_page(runs_dir, *, title: str = "Results in simulation (gym_pour)", validation=None) -> str:
    """The page from ``<runs_dir>/<experiment>/report.json`` files and, when found, a
    ``validation.json`` (``validation``, or ``<runs_dir>/validation/`` or its sibling ``validation/``)."""
    runs_dir = Path(runs_dir)
    command = f"lerobot-particle results --runs {runs_dir}" + (f" --validation {validation}" if validation else "")
    if validation is None:
        validation = next((p for p in (runs_dir / "validation" / "validation.json",
                                       runs_dir.parent / "validation" / "validation.json") if p.is_file()), None)
    rows, sections, reports = [], [], {}
    for name, (what, thesis, ref) in EXPERIMENTS.items():
        path = runs_dir / name / "report.json"
        if not path.is_file():
            continue
        report = reports[name] = json.loads(path.read_text())
        s, meta = report["summary"], report["meta"]
        what = f"{what}, {_grid_size(report['trials'])}"
        rows.append(
            f"| {what} | {_valid(s)} | {_pct(s['perfect_rate'])} | "
            f"{s['infeasible']} | {_all(s)} | {_pct(thesis)} | {ref} | {meta.get('seed')} | `{meta.get('commit')}` |"
        )
        sections.append(f"### {what}\n\n`{name}/report.json` — "
                        f"{meta.get('machine')}, {meta.get('utc')} UTC, {meta.get('wall_s', 0):.0f} s\n\n"
                        f"```\n{table_5_3(report['trials'])}\n```\n")
    grid = runs_dir / "franka_grid" / "report.json"
    if grid.is_file():  # thesis 5.6 compares the Kinova with the Franka on the row-2 subset
        report = json.loads(grid.read_text())
        row2 = [t for t in report["trials"] if t["configuration"].count("2") == 2]
        if row2:
            s, meta = summarize(row2), report["meta"]
            what, thesis, ref = EXPERIMENTS["franka_row2"]
            reports["franka_row2"] = {"summary": s, "trials": row2, "meta": meta}
            rows.append(
                f"| {what} (subset of franka_grid) | {_valid(s)} | "
                f"{_pct(s['perfect_rate'])} | {s['infeasible']} | {_all(s)} | {_pct(thesis)} | {ref} | {meta.get('seed')} | "
                f"`{meta.get('commit')}` |")
    if not rows:
        raise EvaluationError(f"{runs_dir}: no <experiment>/report.json found; run the experiments first (docs/experiments.md)")
    head = (
        f"# {title}\n\nGenerated by `{command}` from the grid-eval reports; do not edit.\n"
        "Success = perfect (no spill) or near (< 10 % spilled) over the executed trials; infeasible trials are not graded "
        "(thesis 5.2); 'success, all trials' counts them as failures. [low–high]: the 95 % Wilson score interval of a "
        "rate. The thesis figures are real-robot results with chickpeas (Table 5.3: 51 successes of 77 executed, "
        "96 trials).\n\n"
        "| experiment | success | perfect | infeasible | success, all trials | thesis | thesis reference | seed | commit |\n"
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |\n"
    )
    others = "".join(_validation_section(runs_dir / folder / "validation.json", what)
                     for folder, what in OTHER_VALIDATIONS.items())
    return (head + "\n".join(rows) + "\n" + _validation_section(Path(validation) if validation else None) + others
            + _differences_section(reports) + _visual_section(runs_dir) + _privileged_section(runs_dir)
            + _closed_loop_section(runs_dir) + _pour_offset_section(runs_dir)
            + "\n## Per-configuration outcomes (P / N / F / 0 in %)\n\n" + "\n".join(sections))


def write_results_page(runs_dir, output, validation=None, title: str = "Results in simulation (gym_pour)") -> Path:
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(build_results_page(runs_dir, validation=validation, title=title))
    return output
