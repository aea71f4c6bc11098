"""Every evaluation split, defined once: its grid-eval flags, its label and the thesis' figure.

The main job (``main_job.py``), the experiment runners (``experiments.py``) and the results page
(``results_page.py``) all read these tables. A split's report lives in
``<runs>/<folder>/report.json``; ``folder`` is the split's name, prefixed by its group where
the group runs several policies or modes (``loop_<name>/<mode>``, ``visual_<name>/<policy>``).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..baseline.record import BASELINE_CONFIGURATIONS
from .protocol import KINOVA_ROW2, LOOP_REPLAN_HZ  # noqa: F401  (the loop runs' rate)

#: Thesis Table 5.3 (66.2 %), the figure every Franka-grid row is set beside.
_TABLE_5_3 = (0.662, "Table 5.3: 51/77 = 66.2 %")
_TABLE_5_7 = (0.625, "Table 5.7: 62.5 %")
#: The off-grid split: each object uniformly within this many metres (per axis) of its grid point.
OFF_GRID_JITTER_M = 0.10
_SUBSET = tuple(BASELINE_CONFIGURATIONS)
#: A split flag the experiment runner replaces by the main job's prepared dataset (``<runs>/prepared``).
PREPARED_PLACEHOLDER = "{prepared}"
#: The non-learned reference (policy/reference.py): the main job's training demonstrations replace the model.
REFERENCE_FLAGS = ("--nearest-demonstration", PREPARED_PLACEHOLDER)


@dataclass(frozen=True)
class Split:
    """One grid evaluation: what runs (robot, configurations, grid-eval flags) and how the
    results page labels it beside the thesis.

    ``configurations``: None for all 24. ``trials``: per configuration (None: the runner's
    ``--trials``; ``baseline-eval`` scales it by ``--trial-scale``). ``seed``: None for the
    runner's ``--seed``. ``thesis``: the thesis' success rate as a fraction (None: not in the
    thesis). ``compare_with``: the splits it changes one thing of, in order of preference (the
    results page's differences section).
    """

    name: str
    label: str
    robot: str = "franka"
    configurations: tuple[str, ...] | None = None
    flags: tuple[str, ...] = ()
    trials: int | None = None
    seed: int | None = None
    thesis: float | None = None
    thesis_reference: str = "–"
    compare_with: tuple[str, ...] = ()
    target: float | None = None  # closed loop: the success over all trials it should reach
    # the grid-eval protocol: every split so far is the lifted one (the bottle starts in the hand,
    # thesis 5.2); "full": the arm grasps it from the table (gym_pour's Pour*Full-v0)
    protocol: str = "lifted"
    # the run folder under ``--runs`` whose main-job checkpoint and prepared dataset the split evaluates
    # (None: the runs folder's own); TABLE_JOB: the job trained on demonstrations anywhere on the table
    job: str | None = None

    def grid_eval_args(self, *, seed: int, trials: int) -> list[str]:
        """The ``lerobot-particle grid-eval`` arguments of this split (without policy and output):
        ``trials`` per configuration, and ``seed`` unless the split names its own."""
        args = ["--robot", self.robot, "--protocol", self.protocol, "--trials", str(trials),
                "--seed", str(seed if self.seed is None else self.seed), *self.flags]
        if self.configurations is not None:
            args += ["--configurations", *self.configurations]
        return args


def _table(*splits: Split) -> dict[str, Split]:
    return {s.name: s for s in splits}


_ABLATION_REFERENCE = ("ablation_full", "franka_grid")
#: Table 5.4's variants (and random order, 5.3.1; no pour-point correction) as (name, label, grid-eval flags)
_ABLATIONS = (
    ("no_rotation", "ablation: no rotation correction", ("--no-rotation-correction",)),
    ("single", "ablation: single inference", ("--single-inference",)),
    ("random_order", "ablation: random point order", ("--random-point-order",)),
    ("no_pour_point", "ablation: no pour-point correction", ("--policy-override", "pour_point_correction=[]")),
)

#: The main job's grids (``make demo``): one checkpoint on every arm; first the full task (the arm grasps
#: the bottle from the table, pours, puts it back), then the lifted protocol (the bottle starts in the
#: hand, thesis 5.2) on the same trial seeds.
MAIN_JOB = _table(
    Split("franka_full", "Franka grid, full task", protocol="full",
          thesis_reference="– (thesis 5.2 puts the bottle in the gripper by hand)", compare_with=("franka_grid",)),
    Split("kinova_row2_full", "Kinova, row-2 configurations, full task", robot="kinova", configurations=KINOVA_ROW2,
          protocol="full", thesis_reference="–", compare_with=("kinova_row2",)),
    Split("ur5e_full", "UR5e grid, full task", robot="ur5e", protocol="full", thesis_reference="–",
          compare_with=("ur5e_grid",)),
    Split("franka_grid", "Franka grid, lifted", thesis=_TABLE_5_3[0], thesis_reference=_TABLE_5_3[1]),
    Split("kinova_row2", "Kinova (no retraining), row-2 configurations, lifted", robot="kinova",
          configurations=KINOVA_ROW2, thesis=_TABLE_5_7[0], thesis_reference=_TABLE_5_7[1], compare_with=("franka_row2",)),
    Split("ur5e_grid", "UR5e, 6 joints (no retraining), lifted", robot="ur5e", thesis_reference="– (not in the thesis)",
          compare_with=("franka_grid",)),
)

#: The whole table (gym_pour/placement.py): a main job on demonstrations drawn anywhere on the table but its
#: far left corner (``main-job --placement table --output <runs>/table_job``), evaluated with the cup in that
#: corner; beside it the same job where its demonstrations stood, the grid-trained main job in the corner, the
#: reference and Table 5.4's variants, 96 placements each on the same trial seeds.
TABLE_JOB = "table_job"
TABLE_TRIALS = 96
_HELD_OUT = ("--placement", "table_held_out")
HARD_TABLE = _table(
    Split("table_held_out", "whole table, cup in the held-out corner (demonstrations anywhere else)", flags=_HELD_OUT,
          trials=TABLE_TRIALS, job=TABLE_JOB, thesis_reference="– (beyond the thesis)"),
    Split("table_seen", "whole table where the demonstrations stood", flags=("--placement", "table"),
          trials=TABLE_TRIALS, job=TABLE_JOB, thesis_reference="– (beyond the thesis)", compare_with=("table_held_out",)),
    Split("table_held_out_grid_model", "whole table, held-out corner, the main job's grid-trained model", flags=_HELD_OUT,
          trials=TABLE_TRIALS, thesis_reference="– (what continuous demonstrations earn)", compare_with=("table_held_out",)),
    Split("reference_table_held_out", "reference: the nearest demonstrations replayed, whole table, held-out corner",
          flags=(*REFERENCE_FLAGS, *_HELD_OUT), trials=TABLE_TRIALS, job=TABLE_JOB,
          thesis_reference="– (what the model adds)", compare_with=("table_held_out",)),
    *(Split(f"table_held_out_{name}", f"whole table, held-out corner, {label}", flags=(*flags, *_HELD_OUT),
            trials=TABLE_TRIALS, job=TABLE_JOB, compare_with=("table_held_out",)) for name, label, flags in _ABLATIONS),
)
#: What stands in the way (gym_pour/obstacles.py), the 12-configuration subset x 4 per kind: a main job on
#: demonstrations with an obstacle drawn per demonstration, so that the human's detours are in the data
#: (``main-job --obstacles none box bottle shelf --output <runs>/obstacle_job``), the policy keeping the bottle
#: and the arm clear of the scene cloud; beside it the grid-trained main job, the same model blind to the cloud,
#: the reference and Table 5.4's variants, on the same trial seeds.
OBSTACLE_JOB = "obstacle_job"
OBSTACLE_KINDS = ("box", "bottle", "shelf")
_OBSTACLE_LABELS = {"box": "a box between bottle and cup", "bottle": "a second bottle beside the cup",
                    "shelf": "a shelf edge above the path"}
HARD_OBSTACLES = _table(*(split for kind in OBSTACLE_KINDS for split in (
    Split(f"obstacle_{kind}", f"obstacle: {_OBSTACLE_LABELS[kind]} (demonstrations with obstacles)", configurations=_SUBSET,
          flags=("--obstacle", kind), trials=4, job=OBSTACLE_JOB, thesis_reference="– (thesis 6.2: not modeled)"),
    Split(f"obstacle_{kind}_grid_model", f"obstacle: {_OBSTACLE_LABELS[kind]}, the main job's model (no obstacle in its data)",
          configurations=_SUBSET, flags=("--obstacle", kind), trials=4, compare_with=(f"obstacle_{kind}",)),
    Split(f"obstacle_{kind}_blind", f"obstacle: {_OBSTACLE_LABELS[kind]}, the scene cloud ignored (obstacle_clearance_m=null)",
          configurations=_SUBSET, flags=("--obstacle", kind, "--policy-override", "obstacle_clearance_m=null"), trials=4,
          job=OBSTACLE_JOB, compare_with=(f"obstacle_{kind}",)),
    Split(f"reference_obstacle_{kind}", f"reference: the nearest demonstrations replayed, {_OBSTACLE_LABELS[kind]}",
          configurations=_SUBSET, flags=(*REFERENCE_FLAGS, "--obstacle", kind), trials=4, job=OBSTACLE_JOB,
          thesis_reference="– (what the model adds)", compare_with=(f"obstacle_{kind}",)),
    *(Split(f"obstacle_{kind}_{name}", f"obstacle: {_OBSTACLE_LABELS[kind]}, {label}", configurations=_SUBSET,
            flags=(*flags, "--obstacle", kind), trials=4, job=OBSTACLE_JOB, compare_with=(f"obstacle_{kind}",))
      for name, label, flags in _ABLATIONS))))

#: ``lerobot-particle experiments``: the thesis' further experiments with the main job's checkpoint.
#: The thesis ran its ablations and unseen objects on 2 configurations x 4 trials; here the ablations
#: run on the whole grid and the unseen objects on the 12-configuration subset, on the main grid's seeds.
EXPERIMENTS = _table(
    Split("franka_grid_seed7", "Franka grid, seed 7 (never used for tuning)", seed=7, thesis=_TABLE_5_3[0],
          thesis_reference=_TABLE_5_3[1]),
    Split("kinova_grid", "Kinova (no retraining), all configurations", robot="kinova",
          thesis_reference="– (the thesis ran row 2 only)", compare_with=("franka_grid",)),
    Split("ablation_full", "ablation: full pipeline", thesis=1.0, thesis_reference="Table 5.4: 8/8 (A1->C1, A2->C2)"),
    Split("ablation_no_rotation", "ablation: no rotation correction", flags=("--no-rotation-correction",),
          thesis=0.875, thesis_reference="Table 5.4: 7/8 (A1->C1, A2->C2)", compare_with=_ABLATION_REFERENCE),
    Split("ablation_single", "ablation: single inference", flags=("--single-inference",), thesis=0.75,
          thesis_reference="Table 5.4: 6/8 (A1->C1, A2->C2)", compare_with=_ABLATION_REFERENCE),
    Split("ablation_no_feasibility", "ablation: no feasibility filter (the thesis' planner)",
          flags=("--no-feasibility-filter",), compare_with=_ABLATION_REFERENCE),
    Split("random_order", "ablation: random point order (5.3.1)", flags=("--random-point-order",),
          thesis_reference="5.3.1: erratic, not executable", compare_with=_ABLATION_REFERENCE),
    Split("ablation_no_pour_point", "ablation: no pour-point correction (pour_point_correction=[])",
          flags=("--policy-override", "pour_point_correction=[]"), thesis=_TABLE_5_3[0],
          thesis_reference=_TABLE_5_3[1], compare_with=("franka_grid",)),
    Split("cup_white", "unseen white cup (8.5 cm)", configurations=_SUBSET, flags=("--cup", "white"), thesis=0.25,
          thesis_reference="Table 5.6: 25 %", compare_with=_ABLATION_REFERENCE),
    Split("cup_green", "unseen green cup (8.5 cm, other shape)", configurations=_SUBSET, flags=("--cup", "green"),
          thesis=0.50, thesis_reference="Table 5.6: 50 %", compare_with=_ABLATION_REFERENCE),
    Split("cup_yellow", "unseen yellow cup (7.2 cm)", configurations=_SUBSET, flags=("--cup", "yellow"), thesis=0.0,
          thesis_reference="Table 5.6: 0 %", compare_with=_ABLATION_REFERENCE),
    Split("bottle_tall", "unseen bottle (24.5 cm, 2.8 cm opening)", configurations=_SUBSET,
          flags=("--bottle", "tall"), thesis=0.25, thesis_reference="Table 5.6: 2/8", compare_with=_ABLATION_REFERENCE),
    Split("off_grid", "off the grid: objects within 10 cm of their grid points (demonstrations: 3 mm)",
          flags=("--position-jitter", str(OFF_GRID_JITTER_M)), compare_with=_ABLATION_REFERENCE),
    Split("reference_full", "reference: the nearest demonstrations replayed, no model (full task)", protocol="full",
          flags=REFERENCE_FLAGS, thesis_reference="– (what the model adds)", compare_with=("franka_full",)),
    Split("reference_grid", "reference: the nearest demonstrations replayed, no model (lifted)", flags=REFERENCE_FLAGS,
          thesis_reference="– (what the model adds)", compare_with=("franka_grid",)),
    Split("reference_off_grid", "reference, off the grid (10 cm)", flags=(*REFERENCE_FLAGS, "--position-jitter",
          str(OFF_GRID_JITTER_M)), thesis_reference="– (what the model adds)", compare_with=("off_grid",)),
    # Table 5.4's variants and the pour point where the default still leaves room: off the grid, and the full task
    *(Split(f"off_grid_{name}", f"off the grid (10 cm), {label}", flags=(*flags, "--position-jitter",
            str(OFF_GRID_JITTER_M)), compare_with=("off_grid",)) for name, label, flags in _ABLATIONS),
    *(Split(f"full_{name}", f"full task, {label}", protocol="full", flags=flags, compare_with=("franka_full",))
      for name, label, flags in _ABLATIONS),
    # the full task's slip is physical: the pads' sliding friction drops at the tilt onset (a wet bottle)
    *(Split(f"full_wet_pads_{tag}", f"full task, pads at friction {mu} from the tilt onset (a physical slip)",
            protocol="full", flags=("--grasp-slip", f'{{"pad_friction": {mu}, "at": "tilt_onset"}}'),
            compare_with=("franka_full",)) for tag, mu in (("0p2", 0.2), ("0p02", 0.02))),
    Split("reference_kinova_row2_full", "reference: the nearest demonstrations replayed, Kinova row 2 (full task)",
          robot="kinova", configurations=KINOVA_ROW2, protocol="full", flags=REFERENCE_FLAGS,
          thesis_reference="– (what the model adds)", compare_with=("kinova_row2_full",)),
    Split("reference_ur5e_full", "reference: the nearest demonstrations replayed, UR5e (full task)", robot="ur5e",
          protocol="full", flags=REFERENCE_FLAGS, thesis_reference="– (what the model adds)",
          compare_with=("ur5e_full",)),
    *HARD_TABLE.values(),
    *HARD_OBSTACLES.values(),
)

#: A row the results page derives from the Franka grid's report (thesis 5.6 compares the arms on row 2).
FRANKA_ROW2 = Split("franka_row2", "Franka, row-2 configurations", configurations=KINOVA_ROW2, thesis=0.542,
                    thesis_reference="5.6: 54.2 %")

#: ``lerobot-particle closed-loop-eval``: open loop (the thesis) and closed loop on the same splits
#: and seeds, Franka (reports in ``loop_<name>/<open|closed>``). ``target``: the closed loop's aim.
CLOSED_LOOP = _table(
    Split("main", "main grid, 24 configurations x 4"),
    Split("cup_shift", "cup shifted 5 cm at tilt onset, 12 x 4", configurations=_SUBSET,
          flags=("--cup-shift", '{"offset_m": [0.05, 0.0], "at": "tilt_onset"}'), target=0.80),
    Split("grasp_slip", "bottle slips 1.5 cm / 10 deg mid-transport (step 5; scripted, lifted), 12 x 4",
          configurations=_SUBSET,
          flags=("--grasp-slip", '{"offset_m": [0.0, 0.0, -0.015], "rotation_deg": [0.0, 10.0, 0.0], "at": 5}'),
          target=0.80),
    Split("first_frame_noise", "first frame 5x noisier, 12 x 4", configurations=_SUBSET,
          flags=("--first-frame-noise", "5"), target=0.80),
    Split("cup_yellow", "unseen yellow cup (7.2 cm), 12 x 4", configurations=_SUBSET, flags=("--cup", "yellow"),
          target=0.70),
    Split("bottle_tall", "unseen tall bottle, 12 x 4", configurations=_SUBSET, flags=("--bottle", "tall"), target=0.70),
)

#: the amount job (``main-job --fills ... --pour-amounts ... --output <runs>/amount_job``): demonstrations at
#: fill x amount, the model conditioned on the request; ``amount-eval --conditioned`` evaluates its checkpoint
#: into ``amount_conditioned_<name>/<mode>``
AMOUNT_JOB = "amount_job"
AMOUNT_JOB_FLAGS = "--demos 96 --fills 0.25 0.5 0.75 1 --pour-amounts 0.25 0.5 0.75 1"
#: ``lerobot-particle amount-eval`` (beyond the thesis, its 6.2): the bottle's fill level (a share of its
#: grain capacity) x the share of its content asked, on the 12-configuration subset, one trial each, open loop
#: and closed loop (reports in ``amount_<name>/<mode>``). The last column (all of it) is the thesis' pour.
AMOUNT_FILLS = (0.25, 0.5, 0.75, 1.0)
AMOUNT_REQUESTS = (0.25, 0.5, 0.75, 1.0)
AMOUNT = _table(*(Split(f"f{round(100 * f)}_a{round(100 * a)}", f"fill {100 * f:.0f} %, {100 * a:.0f} % asked",
                        configurations=_SUBSET, trials=1, flags=("--fill", str(f), "--pour-amount", str(a)))
                  for f in AMOUNT_FILLS for a in AMOUNT_REQUESTS))
#: ``amount-eval --variant NAME``: the fill x amount split with one part changed, on the same trial seeds
#: (reports in ``amount_<name>_<cell>/<mode>``): the non-learned reference and Table 5.4's variants.
AMOUNT_VARIANTS = {"reference": ("reference: the nearest demonstrations replayed", REFERENCE_FLAGS),
                   **{name: (label, flags) for name, label, flags in _ABLATIONS}}

#: ``lerobot-particle baseline-eval`` (thesis 5.4-5.5): the visual baseline and the particle policy on
#: the same splits and seeds (reports in ``visual_<name>/<policy>``). ``thesis``: the thesis' baseline;
#: ``thesis_particle``: its particle policy on the same split.
VISUAL = _table(
    Split("subset", "A->B, A->C, B->C subset (12 configurations)", configurations=_SUBSET, trials=2, thesis=0.594,
          thesis_reference="Table 5.5 / 5.4: 59.4 % vs 72.2 %"),
    Split("cup_white", "unseen white cup", configurations=_SUBSET, flags=("--cup", "white"), trials=4, thesis=0.0,
          thesis_reference="Table 5.6"),
    Split("cup_green", "unseen green cup", configurations=_SUBSET, flags=("--cup", "green"), trials=4, thesis=0.0,
          thesis_reference="Table 5.6"),
    Split("cup_yellow", "unseen yellow cup", configurations=_SUBSET, flags=("--cup", "yellow"), trials=4, thesis=0.0,
          thesis_reference="Table 5.6"),
    Split("bottle_tall", "unseen bottle", configurations=_SUBSET, flags=("--bottle", "tall"), trials=4,
          thesis_reference="Table 5.6 (baseline not run: fixed fingertips)"),
    Split("table_dark", "appearance: dark table", configurations=_SUBSET, flags=("--appearance", "table_dark"),
          trials=4),
    Split("table_texture", "appearance: textured table", configurations=_SUBSET,
          flags=("--appearance", "table_texture"), trials=4),
    Split("background", "appearance: backdrop changed", configurations=_SUBSET, flags=("--appearance", "background"),
          trials=4, thesis=0.0, thesis_reference="5.5: curtain removed, baseline fails completely"),
    Split("lighting", "appearance: other lighting", configurations=_SUBSET, flags=("--appearance", "lighting"),
          trials=4),
)
#: The thesis' particle policy on the visual splits (Tables 5.4, 5.6).
VISUAL_THESIS_PARTICLE = {"subset": 0.722, "cup_white": 0.25, "cup_green": 0.50, "cup_yellow": 0.0, "bottle_tall": 0.25}

#: Every split the results page shows as a row of its main table, in order.
RESULT_ROWS: dict[str, Split] = {**MAIN_JOB, **EXPERIMENTS}
