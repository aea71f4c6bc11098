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

from pathlib import Path

from .errors import EvaluationError
from .registry import AMOUNT, CLOSED_LOOP, FRANKA_ROW2, RESULT_ROWS, VISUAL, VISUAL_THESIS_PARTICLE
from .report import NOT_EXECUTED, TABLE_CONFIGURATION, summarize, table_5_3
from .results_amount import amount_section
from .stats import compare_rates, format_rate

#: every split a row or a comparison may name, by name
_ROWS = {**RESULT_ROWS, FRANKA_ROW2.name: FRANKA_ROW2}


def _read_json(path: Path, what: str, command: str):
    from ..errors import read_json_file

    return read_json_file(path, what, EvaluationError, f"; write it again with `lerobot-particle {command}`, or remove it")


def read_report(path: Path) -> dict:
    """A grid-eval ``report.json``; anything else is an :class:`EvaluationError` naming the file."""
    report = _read_json(path, "grid-eval report", "grid-eval")
    missing = [k for k in ("meta", "summary", "trials") if not isinstance(report, dict) or k not in report]
    if missing:
        raise EvaluationError(f"{path}: not a grid-eval report (no {', '.join(repr(k) for k in missing)}); "
                              "run grid-eval again into that folder or remove it")
    return report


def _visual_section(runs_dir: Path) -> str:
    """Thesis 5.4-5.5: the visual baseline beside the particle policy, same splits and seeds."""
    rows = []
    for split, entry in VISUAL.items():
        what, thesis_base, thesis_ours, ref = (entry.label, entry.thesis, VISUAL_THESIS_PARTICLE.get(split),
                                               entry.thesis_reference)
        reports = {}
        for name in ("baseline", "particle"):
            path = runs_dir / f"visual_{split}" / name / "report.json"
            if path.is_file():
                reports[name] = read_report(path)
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
        rows.append(f"| {what} | {base_type} | {' | '.join(cells)} | {verdict} | {percent(thesis_base)} | {percent(thesis_ours)} | "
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


def _closed_loop_row(what: str, reports: dict[str, dict], target) -> str:
    cells = []
    for mode in ("open", "closed", "closed_segmentation"):
        r = reports.get(mode)
        cells += ["–", "–"] if r is None else [_all(r["summary"]), str(r["summary"]["infeasible"])]
    verdict = "–"
    if "open" in reports and "closed" in reports:
        o, c = reports["open"]["summary"], reports["closed"]["summary"]
        verdict = _verdict("closed", c["success"], c["trials"], o["success"], o["trials"])
    hz = reports.get("closed", {}).get("meta", {}).get("policy_overrides", {}).get("replan_hz", "–")
    wall = " / ".join(_minutes(reports.get(mode)) for mode in ("open", "closed", "closed_segmentation"))
    commits = ", ".join(f"`{c}`" for c in dict.fromkeys(r["meta"].get("commit") for r in reports.values()))
    seed = next(iter(reports.values()))["meta"].get("seed")
    return f"| {what} | {' | '.join(cells)} | {verdict} | {percent(target)} | {hz} | {wall} | {seed} | {commits} |"


def _closed_loop_section(runs_dir: Path) -> str:
    """Open loop (the thesis) and closed loop on the same splits and seeds (``closed-loop-eval``)."""
    rows, found = [], {}
    for split, entry in CLOSED_LOOP.items():
        what, target = entry.label, entry.target
        reports = {m: read_report(p) for m in ("open", "closed", "closed_segmentation")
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
            "as it is observed (`--policy.replan_hz`, docs/policy.md), the clouds through the pixel tracker on the "
            "rendered RGB-D frames ('closed loop') or through each frame's segmentation buffer ('segmentation'). "
            "Success over all trials, infeasible ones counted "
            "as failures; 'closed vs. open': a difference only where the 95 % intervals do not overlap; wall: minutes "
            "of each grid-eval run as it ran (its worker processes and the machine's load differ between rows: each "
            "report's meta says). Produced by `lerobot-particle closed-loop-eval`.\n\n"
            "| split | open loop | infeasible | closed loop | infeasible | segmentation | infeasible | closed vs. open "
            "| target (closed) | replan_hz | wall open / closed / segmentation (min) | seed | commit |\n"
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n" + "\n".join(rows) + "\n")


def grid_size(trials: list[dict]) -> str:
    """'24 configurations x 4' (trials per configuration; a range where they differ)."""
    per: dict[str, int] = {}
    for t in trials:
        per[t["configuration"]] = per.get(t["configuration"], 0) + 1
    lo, hi = min(per.values(), default=0), max(per.values(), default=0)
    if set(per) == {TABLE_CONFIGURATION}:
        return f"{lo} table placements"
    return f"{len(per)} configurations x {lo if lo == hi else f'{lo}-{hi}'}"


def _privileged_section(runs_dir: Path) -> str:
    """The privileged-state baseline (robot demonstrations, true object poses + arm state, no
    images) beside the particle policy and the visual baseline on the same split and seeds."""
    rows = []
    for split, entry in VISUAL.items():
        what = entry.label
        path = runs_dir / f"visual_{split}" / "privileged" / "report.json"
        if not path.is_file():
            continue
        priv = read_report(path)
        cells = [_all(priv["summary"]), str(priv["summary"]["infeasible"])]
        for other in ("particle", "baseline"):
            # the same trials: this split's report of that policy, or (particle) the main grid's matching trials
            sources = [runs_dir / f"visual_{split}" / other / "report.json"]
            if other == "particle" and split == "subset":
                sources.append(runs_dir / "franka_grid" / "report.json")
            matched = None
            for source in sources:
                if source.is_file() and (matched := _matched(read_report(source), priv)) is not None:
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
                       "franka_grid": "Franka grid", "franka_grid_seed7": "Franka grid, seed 7",
                       "ablation_no_pour_point": "Franka grid, no pour-point correction",
                       "kinova_row2": "Kinova, row 2", "kinova_grid": "Kinova, all configurations",
                       "ur5e_grid": "UR5e grid", "off_grid": "off the grid (Franka)"}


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
        report = read_report(path)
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


def _checkpoint(meta: dict) -> str:
    """The first 8 hex digits of the report's checkpoint hash (``grid.policy_source``); "–" before reports had it."""
    sha = meta.get("policy_sha256")
    return f"`{sha[:8]}`" if sha else "–"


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


def percent(x) -> str:
    return "–" if x is None or x != x else f"{100 * x:.1f} %"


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
    for variant, split in _ROWS.items():
        references = split.compare_with
        if variant not in reports or not references:
            continue
        for reference in references:
            if reference in reports and (trials := _matched(reports[reference], reports[variant])) is not None:
                break
        else:
            continue
        a, b = reports[variant]["summary"], summarize(trials)
        subset = "" if len(trials) == len(reports[reference]["trials"]) else f" (its {len(trials)} matching trials)"
        rows.append(f"| {_ROWS[variant].label} | {_ROWS[reference].label}{subset} | {_valid(a)} | {_valid(b)} | "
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


def _validation_section(path: Path | None, what: str = "") -> str:
    """Table 5.1 / 5.2 analogue from a ``validate`` run's ``validation.json``, the thesis beside it."""
    if path is None or not path.is_file():
        return ""
    v = _read_json(path, "validation file", "validate")
    if not isinstance(v, dict) or not {"variants", "mean"} <= set(v):
        raise EvaluationError(f"{path}: not a validation.json of `lerobot-particle validate` (no 'variants' / 'mean'); "
                              "run validate again or remove the file")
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


def build_results_page(runs_dir, *, title: str = "Results in simulation (gym_pour)", validation=None,
                       compare=None) -> str:
    """The page from ``<runs_dir>/<experiment>/report.json`` files and, when found, a
    ``validation.json`` (``validation``, or ``<runs_dir>/validation/`` or its sibling ``validation/``);
    with ``compare``, each split beside an earlier page's reports (``results_seeing.comparison_section``)."""
    from .results_full_task import full_task_section
    from .results_hard import hard_splits_section
    from .results_seeing import comparison_section, tracking_section
    from .results_speed import speed_section

    runs_dir = Path(runs_dir)
    command = (f"lerobot-particle results --runs {runs_dir}" + (f" --validation {validation}" if validation else "")
               + (f" --compare {compare}" if compare else ""))
    if validation is None:
        validation = next((p for p in (runs_dir / "validation" / "validation.json",
                                       runs_dir.parent / "validation" / "validation.json") if p.is_file()), None)
    rows, sections, reports = [], [], {}
    for name, split in RESULT_ROWS.items():
        what, thesis, ref = split.label, split.thesis, split.thesis_reference
        path = runs_dir / name / "report.json"
        if not path.is_file():
            continue
        report = reports[name] = read_report(path)
        s, meta = report["summary"], report["meta"]
        what = f"{what}, {grid_size(report['trials'])}"
        rows.append(
            f"| {what} | {_valid(s)} | {percent(s['perfect_rate'])} | "
            f"{s['infeasible']} | {_all(s)} | {percent(thesis)} | {ref} | {meta.get('seed')} | `{meta.get('commit')}` | "
            f"{_checkpoint(meta)} |"
        )
        sections.append(f"### {what}\n\n`{name}/report.json` — "
                        f"{meta.get('machine')}, {meta.get('utc')} UTC, {meta.get('wall_s', 0):.0f} s\n\n"
                        f"```\n{table_5_3(report['trials'])}\n```\n")
    grid = runs_dir / "franka_grid" / "report.json"
    if grid.is_file():  # thesis 5.6 compares the Kinova with the Franka on the row-2 subset
        report = read_report(grid)
        row2 = [t for t in report["trials"] if t["configuration"].count("2") == 2]
        if row2:
            s, meta = summarize(row2), report["meta"]
            what, thesis, ref = FRANKA_ROW2.label, FRANKA_ROW2.thesis, FRANKA_ROW2.thesis_reference
            reports["franka_row2"] = {"summary": s, "trials": row2, "meta": meta}
            rows.append(
                f"| {what} (subset of franka_grid) | {_valid(s)} | "
                f"{percent(s['perfect_rate'])} | {s['infeasible']} | {_all(s)} | {percent(thesis)} | {ref} | {meta.get('seed')} | "
                f"`{meta.get('commit')}` | {_checkpoint(meta)} |")
    if not rows:
        if not runs_dir.is_dir():
            raise EvaluationError(f"--runs {runs_dir}: no such folder; pass the folder grid-eval wrote its reports under "
                                  "(make demo: runs/main)")
        others = sorted(str(q.parent.relative_to(runs_dir)) for q in runs_dir.glob("*/report.json"))
        known = ", ".join(RESULT_ROWS)
        if others:
            raise EvaluationError(f"{runs_dir}: its reports ({', '.join(others)}) are under no split name the page knows "
                                  f"({known}); rename the folders, or evaluate into those names")
        raise EvaluationError(f"{runs_dir}: no <split>/report.json found (splits: {known}); run the main job or the "
                              "experiments first (docs/experiments.md)")
    head = (
        f"# {title}\n\nGenerated by `{command}` from the grid-eval reports; do not edit.\n"
        "Success = perfect (no spill) or near (< 10 % spilled) over the executed trials; infeasible trials are not graded "
        "(thesis 5.2); 'success, all trials' counts them as failures. [low–high]: the 95 % Wilson score interval of a "
        "rate. The thesis figures are real-robot results with chickpeas (Table 5.3: 51 successes of 77 executed, "
        "96 trials). checkpoint: the first digits of the SHA-256 of the checkpoint's weights and config the "
        "report evaluated (rows of one checkpoint share it).\n\n"
        "| experiment | success | perfect | infeasible | success, all trials | thesis | thesis reference | seed | commit "
        "| checkpoint |\n"
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n"
    )
    earlier = {} if compare is None else {name: read_report(p) for name in RESULT_ROWS
                                          if (p := Path(compare) / name / "report.json").is_file()}
    return (head + "\n".join(rows) + "\n" + comparison_section(reports, earlier, Path(compare) if compare else None)
            + tracking_section(runs_dir) + speed_section(runs_dir)
            + full_task_section(reports, runs_dir) + _validation_section(Path(validation) if validation else None)
            + _differences_section(reports) + hard_splits_section(reports) + _visual_section(runs_dir) + _privileged_section(runs_dir)
            + _closed_loop_section(runs_dir) + amount_section(runs_dir, read_report) + _pour_offset_section(runs_dir)
            + _missing_section(runs_dir, reports)
            + "\n## Per-configuration outcomes (P / N / F / 0 in %)\n\n" + "\n".join(sections))


def _missing_section(runs_dir: Path, reports: dict) -> str:
    """The registry's splits with no report here, and the commands that measure them."""
    from .registry import MAIN_JOB

    missing = {"`lerobot-particle main-job`": [n for n in MAIN_JOB if n not in reports],
               "`lerobot-particle experiments`": [n for n in RESULT_ROWS if n not in MAIN_JOB and n not in reports],
               "`lerobot-particle closed-loop-eval`": [n for n in CLOSED_LOOP
                                                       if not (runs_dir / f"loop_{n}").is_dir()],
               "`lerobot-particle amount-eval`": [n for n in AMOUNT if not (runs_dir / f"amount_{n}").is_dir()],
               "`lerobot-particle baseline-eval` (after `make baseline`)": [n for n in VISUAL
                                                                             if not (runs_dir / f"visual_{n}").is_dir()]}
    lines = [f"- {command}: {', '.join(names)}" for command, names in missing.items() if names]
    if not lines:
        return ""
    return ("\n## Not measured on this checkpoint\n\n"
            "The registry's splits (`lerobot_particle/evaluation/registry.py`) this page has no report of. Each "
            "command writes them into the main job's run folder (`--runs`); earlier checkpoints' figures for them are "
            "in [the archive](results/archive/README.md).\n\n" + "\n".join(lines) + "\n")
