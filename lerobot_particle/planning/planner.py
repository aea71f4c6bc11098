"""The planner: M candidate tracks → the motion an arm executes (thesis 4.3.2, 4.4, and beyond).

For one scene and one action label: Mahalanobis selection (eq. 4.10) → rotation correction →
rigid poses (PCA + Kabsch-Umeyama) → execution poses (anchored to the observed cloud, retimed)
→ optionally the arm's feasibility: candidates in order of D_M², each also spun about the
bottle's own vertical axis, until the arm's IK can follow one. Pure numpy; the diffusion model
that samples the candidates is passed in as a function, so the planner is testable without it.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .. import geometry as g
from ..geometry import FeatureStats
from ..geometry.transforms import matrix_to_quaternion_wxyz, pose_from_position_quaternion, translated
from .actions import displacement_actions, world_displacements
from .feasibility import TrackIK, first_true, target_clearance_failures, tool_offset_from_observation, track_ik
from .kinematics import DEFAULT_TOOL_FRAME, load_arm
from .obstacles import (
    ARM_LINK_RADIUS_M,
    CUP_LIFT_CLEARANCE_M,
    arm_points,
    carried,
    clash_steps,
    clearance,
    first_clear,
    held_body_points,
    lift_over_cloud,
)
from .plan import CORRECTION_TARGETS, Feasibility, Plan, PlanResult, plan_from_candidates

POSE_REFERENCES = ("first", "previous")
SPIN_AXES = ("cloud", "tool")


@dataclass
class PlannerConfig:
    """What the planner does with the candidates; the policy config inherits these fields.

    Thesis 4.4 / 4.3.2: ``use_selection`` (eq. 4.10; off: candidate 0, single inference),
    ``use_rotation_correction`` over the final ``correction_fraction`` of the steps.
    ``correction_target``: ``"mean"`` (the thesis) or ``"least_d2"`` (the share of the correction
    that keeps D_M² smallest; :func:`~lerobot_particle.planning.plan.least_d2_correction`).
    ``selection_distance_conditioned`` (thesis 5.6, its proposal): select and correct with the
    features' distribution at the scene's initial distance between the objects
    (:meth:`FeatureStats.at_initial_distance`) instead of over all distances.

    Execution, beyond the thesis: ``execution_smoothing_window`` (Savitzky-Golay over time of
    the selected track; generated clouds jitter and Kabsch turns jitter into rotations a
    controller cannot follow); ``pose_reference`` "first" fits every frame to frame 0 so
    per-step errors of a not-quite-rigid cloud do not accumulate, "previous" is the thesis'
    chained Kabsch; ``start_anchor_fraction``: the generated first frame's offset from the
    observed cloud fades out over this share of the plan, so the motion is executed relative
    to the target; retiming keeps one step below ``max_rotation_step_deg`` and
    ``max_translation_step_m`` (0 disables it). ``execution_free_spin``: the object is round
    about its own axis (vertical at the first frame), so the poses keep only the swing of the
    generated rotation (:func:`~lerobot_particle.geometry.remove_spin`): the spin that Kabsch
    reads from a generated cloud moves no point of a round bottle but turns the hand about it.

    Feasibility for ``feasibility_arm`` (None: off; a known arm's name or the path of a URDF /
    MJCF robot description, its chain ending at the frame ``feasibility_tool_frame``, the frame
    whose pose ``observation.state`` reports): at most ``feasibility_max_candidates``
    candidates in order of D_M², each with both pose references and each spin of
    ``feasibility_spins_deg`` about the bottle's own axis (applied over the first
    ``feasibility_spin_fraction`` of the plan: a round bottle's spin only changes where the
    hand holds it); the first path whose IK keeps ``feasibility_min_margin_deg`` from every
    joint limit is executed, else the one followed longest. ``feasibility_free_spin``: the spin
    about the bottle's axis is also free at every step (:func:`~lerobot_particle.planning.track_ik`
    with ``spin_axis_tool``; joints weighted by their distance to their limits), and the plan
    executes the spin the IK chose; off: the spin is fixed per path (plain IK, the thesis' fixed grasp).
    ``feasibility_spin_axis``: the bottle's axis the spins turn about, vertical at the first
    frame: "cloud" through :func:`~lerobot_particle.geometry.vertical_axis_xy` of the observed
    cloud (about 1 cm off the true axis in gym_pour), "tool" through the observed tool point (a
    hand that centres the round object it holds, as a parallel gripper does).
    ``feasibility_floor_clearance_m`` (0.08 m; None: off): the plane z = 0 of the base frame is a
    floor (gym_pour: the table top) the elbow and the wrist must keep this far above (capsule
    radius + housing); a path that swings them lower fails, so the search looks on.
    ``feasibility_target_clearance_m`` (0.05 m; None: off): the elbow, the wrist and the hand must
    stay this far outside the target object (its observed cloud as an upright cylinder); a path
    that drives the hand into the cup fails, so the search turns the grasp about the bottle
    instead (:func:`~lerobot_particle.planning.feasibility.target_clearance_failures`); docs/policy.md,
    "Hand clear of the cup". ``feasibility_finger_clearance_m`` (None: off; the full task: 0.005 m):
    the gripper's fingers beside the held bottle must stay this far outside the cup too. The held
    bottle's body (``ArmState.held_points_tool``) stays out of the cup and the table; where none lets it, the
    path lifted over the cup's rim is tried last (:func:`~lerobot_particle.planning.obstacles.lift_over_cloud`).
    ``feasibility_lifts_m`` (beyond the thesis): after every spin fails, the same paths raised by
    each of these heights (m) before the tilt (:func:`~lerobot_particle.geometry.lift_over`: the
    bottle carried over the cup's rim instead of past it); None or (0.0,): no lift (the policy's
    full task: FULL_TASK_LIFTS_M).

    ``pour_point_correction`` (beyond the thesis): the labels whose execution is shifted so that
    the opening pours where the demonstrations' does on average at their deepest tilt, held
    there while the object is tilted past 90 degrees
    (:func:`~lerobot_particle.geometry.pour_point_shift`, the statistics' ``pour_point_mean``);
    () off, the thesis.

    ``obstacle_clearance_m`` (beyond the thesis; None: off): the carried bottle and the arm stay this
    far from the scene cloud ``obstacle_world`` (:mod:`~lerobot_particle.planning.obstacles`).
    """

    use_selection: bool = True
    use_rotation_correction: bool = True
    correction_fraction: float = 0.25
    correction_target: str = "least_d2"  # the thesis' "mean" over-tilts the pour (docs/policy.md)
    selection_distance_conditioned: bool = False
    execution_smoothing_window: int = 21
    pose_reference: str = "first"
    start_anchor_fraction: float = 0.5
    max_rotation_step_deg: float = 5.0
    max_translation_step_m: float = 0.015
    execution_free_spin: bool = False
    feasibility_arm: str | None = None
    feasibility_tool_frame: str = DEFAULT_TOOL_FRAME
    feasibility_min_margin_deg: float = 2.0
    feasibility_spins_deg: tuple[float, ...] = (0.0, 45.0, -45.0, 90.0, -90.0, 135.0, -135.0, 180.0)
    feasibility_spin_fraction: float = 0.4
    feasibility_free_spin: bool = False
    feasibility_spin_axis: str = "cloud"
    feasibility_floor_clearance_m: float | None = 0.08
    feasibility_target_clearance_m: float | None = 0.05
    feasibility_finger_clearance_m: float | None = None
    feasibility_max_candidates: int = 10
    feasibility_lifts_m: tuple[float, ...] | None = None
    pour_point_correction: tuple[str, ...] = ("pour",)
    obstacle_clearance_m: float | None = 0.02
    # control steps a label's T frames are executed over before the velocity-limited retiming (which still slows the
    # fast parts): the full task's pick and place at 3 s each; a label not named: a frame a step (thesis: T = 100, 10 s)
    stage_steps: dict = dataclasses.field(default_factory=lambda: {"pick": 30, "place": 30})

    @classmethod
    def from_config(cls, config) -> PlannerConfig:
        """The planner fields of any object that has them (e.g. ``ParticleDiffusionConfig``)."""
        return cls(**{f.name: getattr(config, f.name) for f in dataclasses.fields(cls)})


@dataclass(frozen=True)
class ArmState:
    """The arm as observed: joint angles ``q_rad`` (n,) and the tool pose ``T_base_tool`` (4, 4);
    ``held_points_tool`` (H, 3), the held object's body in the tool frame (it moves with the hand), kept out of the cup."""

    q_rad: np.ndarray
    T_base_tool: np.ndarray
    held_points_tool: np.ndarray | None = None

    @classmethod
    def from_observation_state(cls, state) -> ArmState:
        """From one ``observation.state`` row (7 + n,): tool xyz (m), quaternion wxyz, n joint angles (rad)."""
        s = np.asarray(state, dtype=np.float64)
        return cls(q_rad=s[7:].copy(), T_base_tool=pose_from_position_quaternion(s[:3], s[3:7]))


#: the feasibility search's first IK batches, in (candidate, pose reference) pairs; then all the rest in one
#: (an IK step costs about as much for one path as for a few dozen: the kinematics' per-call overhead dominates)
SEARCH_BATCH_PAIRS = (1, 3)


@dataclass(frozen=True)
class _Attempt:
    feasible: bool
    reach: int  # steps the arm follows (all of them when feasible)
    plan: Plan
    poses: np.ndarray
    D_world: np.ndarray
    ik: TrackIK
    spin_index: int
    pose_reference: str
    lift_m: float = 0.0  # the row's largest lift (feasibility_lifts_m, or over the scene cloud)


#: (moving world cloud (n, 3), target world cloud (n, 3), label) -> (candidates (M, T, N, 3), moving (N, 3), target (N, 3),
#: cup centre (3,)), all but the centre in the cup frame
SampleCandidates = Callable[[np.ndarray, np.ndarray, str], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]


#: a lifted path (feasibility_lifts_m) is back at its own height by the step that tilts the bottle this far (deg): before any grain pours
LIFT_UNTIL_TILT_DEG = 30.0
#: a chained stage starts upright where the moving object's axis is within this of where it began (deg)
UPRIGHT_START_MAX_TILT_DEG = 10.0


def starts_upright(D_acc) -> bool:
    """Whether a chained stage starts with the object as upright as the chain's first frame: the
    displacement so far D_acc (4, 4) tilts its vertical axis by at most UPRIGHT_START_MAX_TILT_DEG."""
    return bool(np.asarray(D_acc)[2, 2] >= math.cos(math.radians(UPRIGHT_START_MAX_TILT_DEG)))


class Planner:
    """Turns candidate tracks into an executable plan (see the module docstring)."""

    def __init__(self, config: PlannerConfig):
        for name, allowed in (("pose_reference", POSE_REFERENCES), ("feasibility_spin_axis", SPIN_AXES),
                              ("correction_target", CORRECTION_TARGETS)):
            if getattr(config, name) not in allowed:
                raise g.GeometryError(f"{name}: expected one of {allowed}, got {getattr(config, name)!r}")
        self.config = config
        self.arm = load_arm(config.feasibility_arm, config.feasibility_tool_frame) if config.feasibility_arm else None

    def plan_chain(self, labels: Sequence[str], moving_world, target_world, sample: SampleCandidates,
                   stats_for: Callable[[str], FeatureStats], arm_state: ArmState | None = None,
                   obstacle_world=None) -> PlanResult:
        """Plan ``labels`` in turn (e.g. pick, then pour): each stage is conditioned on the moving cloud carried rigidly by
        the previous stage's final displacement; the actions are the displacements since the first stage's first frame."""
        cloud, target = np.asarray(moving_world, dtype=np.float64), np.asarray(target_world, dtype=np.float64)
        D_acc, parts, stages = np.eye(4), [], []
        for k, label in enumerate(labels):
            candidates, moving_cup, target_cup, centre = sample(cloud, target, label)
            planner = self
            if not starts_upright(D_acc) and len(self.config.feasibility_spins_deg) > 1:
                # the spins turn about the vertical, the axis of an upright bottle only: a stage that
                # starts tilted (the place after a pour) would end tilted
                planner = Planner(dataclasses.replace(self.config, feasibility_spins_deg=(0.0,)))
            res = planner.plan_candidates(label, candidates, moving_cup, target_cup, centre, stats_for, arm_state,
                                          obstacle_world, observed_cup=(cloud - centre, target - centre))
            P = res.poses_world
            D = P @ np.linalg.inv(P[0]) @ D_acc
            parts.append(D if k == 0 else D[1:])
            step = P[-1] @ np.linalg.inv(P[0])
            cloud = cloud @ step[:3, :3].T + step[:3, 3]
            D_acc = D[-1]
            if arm_state is not None:  # the next stage starts where this one's IK ended
                arm_state = ArmState(res.feasibility.q_end, step @ arm_state.T_base_tool, arm_state.held_points_tool)
            stages.append(res)
        D_all = np.concatenate(parts)
        actions = np.concatenate([D_all[:, :3, 3], matrix_to_quaternion_wxyz(D_all[:, :3, :3])], axis=1)
        return dataclasses.replace(stages[-1], stages=tuple(stages), actions=actions.astype(np.float32),
                                   poses_world=D_all @ stages[0].poses_world[0])

    def plan_candidates(self, label: str, candidates, moving_cup, target_cup, cup_centre,
                        stats_for: Callable[[str], FeatureStats], arm_state: ArmState | None = None,
                        obstacle_world=None, observed_cup=None) -> PlanResult:
        """One label's plan from its candidates (M, T, N, 3) and the observed clouds (N, 3), cup
        frame; ``stats_for(label)`` gives μ_a, Σ_a (asked only when selection or correction is on);
        ``obstacle_world`` (M, 3): the scene cloud to keep clear of (None: nothing in the way).
        ``observed_cup``: (moving (n, 3), target (n_t, 3)), the clouds as observed, before their resampling to
        the model's N points, cup frame: the pour point is read from them (None: from the N-point clouds). The
        opening is a cloud's highest point, which N points can leave below the bottle's top; tilted past 90
        degrees, an opening read too low pours farther along (docs/policy.md, "Where it pours")."""
        cfg = self.config
        obstacle = (None if obstacle_world is None or cfg.obstacle_clearance_m is None or len(obstacle_world) == 0
                    else np.asarray(obstacle_world, dtype=np.float64).reshape(-1, 3))
        body = None if obstacle is None else held_body_points(np.asarray(moving_cup) + cup_centre)
        pour_point = label in cfg.pour_point_correction
        need_stats = cfg.use_selection or cfg.use_rotation_correction or pour_point
        stats = stats_for(label) if need_stats else FeatureStats(np.zeros(3), np.eye(3), 0)
        if need_stats and cfg.selection_distance_conditioned:
            stats = stats.at_initial_distance(g.initial_distance(moving_cup, target_cup))
        if pour_point and stats.pour_point_mean is None:
            raise g.GeometryError(
                f"pour_point_correction={list(cfg.pour_point_correction)} but the statistics of {label!r} carry no pour "
                f"point (a dataset prepared before it was kept, or an action whose demonstrations do not start "
                f"upright): re-run `lerobot-particle prepare` and `lerobot-particle refresh-stats`, or pass "
                f"--policy.pour_point_correction=[]")
        goal, pour_note = (stats.pour_point_mean, "corrected") if pour_point else (None, None)
        pour_clouds = (moving_cup, target_cup) if observed_cup is None else observed_cup
        if goal is not None:
            try:  # the opening is read from the observed cloud: upright, off the target's axis
                g.check_pourable(*pour_clouds)
            except g.GeometryError as exc:
                goal, pour_note = None, f"not corrected: {exc}"
                logging.getLogger("lerobot_particle").warning("pour-point correction skipped for %r: %s", label, exc)
        plan = self.select(candidates, target_cup, stats)
        steps = dict(cfg.stage_steps).get(label)
        poses = self.execution_poses(plan, moving_cup, target_cup, goal, steps, pour_clouds)
        if obstacle is not None and arm_state is None:  # without an arm, selection keeps the bottle clear
            def path(index: int):
                plan_i = plan if index == plan.index else self.select(candidates, target_cup, stats, index,
                                                                       features=plan.features)
                poses_i = self.execution_poses(plan_i, moving_cup, target_cup, goal, steps, pour_clouds)
                return plan_i, poses_i, world_displacements(poses_i, cup_centre)
            plan, poses = first_clear(self._order(plan, len(candidates)), path, body, obstacle, cfg.obstacle_clearance_m)
        D_world = world_displacements(poses, cup_centre)
        feasibility = None
        if arm_state is not None:
            if self.arm is None:
                raise g.GeometryError("arm_state given but the planner has no feasibility_arm; set one or pass None")
            attempt, tried = self._search_feasible(plan, poses, candidates, moving_cup, target_cup, cup_centre, stats,
                                                   arm_state, goal, steps, obstacle, body, pour_clouds)
            plan, poses, D_world = attempt.plan, attempt.poses, attempt.D_world
            ik, k, spins = attempt.ik, attempt.spin_index, self._spins_deg()
            feasibility = Feasibility(arm=self.arm.name, feasible=bool(ik.feasible[k]), tried=tried,
                                      pose_reference=attempt.pose_reference, spin_deg=float(spins[k % len(spins)]),
                                      lift_m=attempt.lift_m,
                                      first_failure=int(ik.first_failure[k]), q_end=ik.q[k, -1].copy(),
                                      min_margin_rad=float(ik.margin_rad[k].min()))
        poses_world = D_world @ translated(poses[0], cup_centre)
        return PlanResult(label=label, plan=plan, candidates=candidates, cup_centre=cup_centre, target_cup=target_cup,
                          poses_world=poses_world, actions=displacement_actions(D_world), feasibility=feasibility,
                          pour_point=pour_note,
                          obstacle_clearance_m=None if obstacle is None else clearance(carried(body, D_world), obstacle))


    def select(self, candidates, target_cup, stats: FeatureStats, index: int | None = None,
               pose_reference: str | None = None, features: np.ndarray | None = None) -> Plan:
        """Selection, correction and rigid poses (:func:`plan_from_candidates`) as configured;
        ``index`` / ``pose_reference`` override the choice of candidate and pose estimate;
        ``features``: the candidates' features, when a plan of the same candidates has them."""
        cfg = self.config
        return plan_from_candidates(candidates, target_cup, stats, select=cfg.use_selection,
                                    correct=cfg.use_rotation_correction, correction_fraction=cfg.correction_fraction,
                                    smoothing_window=cfg.execution_smoothing_window, index=index,
                                    pose_reference=pose_reference or cfg.pose_reference,
                                    correction_target=cfg.correction_target, features=features)

    def execution_poses(self, plan: Plan, moving_cup: np.ndarray, target_cup: np.ndarray | None = None,
                        pour_point_goal_m: np.ndarray | None = None, steps: int | None = None,
                        pour_clouds=None) -> np.ndarray:
        """The poses (K, 4, 4), cup frame, that execute ``plan``: anchored to the observed moving cloud; with
        ``pour_point_goal_m`` (3,) shifted so that the observed cloud, carried by them, pours at that offset from
        the target (:func:`~lerobot_particle.geometry.pour_point_shift`; both read from ``pour_clouds``, (moving,
        target) cup frame, when given, else ``moving_cup``, ``target_cup``); resampled to ``steps`` (None: as is),
        then retimed."""
        cfg = self.config
        poses = plan.poses
        if cfg.start_anchor_fraction > 0:
            poses = g.anchor_start(poses, moving_cup.mean(axis=0) - plan.track[0].mean(axis=0), cfg.start_anchor_fraction)
        if cfg.execution_free_spin:
            poses = g.remove_spin(poses)
        if pour_point_goal_m is not None:
            moving_pour, target_pour = (moving_cup, target_cup) if pour_clouds is None else pour_clouds
            if target_pour is None:
                raise g.GeometryError("execution_poses: a pour-point goal needs the target cloud target_cup")
            poses = poses.copy()
            poses[:, :3, 3] += g.pour_point_shift(g.apply_poses(moving_pour, poses), target_pour, pour_point_goal_m)
        if steps is not None:
            poses = g.resample_poses(poses, steps)
        if cfg.max_rotation_step_deg > 0 and cfg.max_translation_step_m > 0:
            poses = g.retime_poses(poses, math.radians(cfg.max_rotation_step_deg), cfg.max_translation_step_m)
        return poses

    def _order(self, plan: Plan, m: int) -> np.ndarray:
        """The candidates the searches try, in order of D_M² (selection off: as sampled), at most ``feasibility_max_candidates``."""
        order = np.argsort(plan.scores, kind="stable") if self.config.use_selection else np.arange(m)
        return order[:max(1, self.config.feasibility_max_candidates)]

    def _spins_deg(self) -> list[float]:
        return [0.0] + [a for a in self.config.feasibility_spins_deg if a != 0]

    def _lifts_m(self) -> list[float]:
        return [0.0] + [h for h in self.config.feasibility_lifts_m or () if h != 0]

    def _search_feasible(self, plan: Plan, poses, candidates, moving_cup, target_cup, cup_centre, stats,
                         arm_state: ArmState, pour_point_goal_m=None, steps: int | None = None,
                         obstacle=None, body_world=None, pour_clouds=None) -> tuple[_Attempt, int]:
        """The first (candidate, pose reference) the arm can follow, in order of D_M², or the one
        it follows longest; and how many candidates were tried.

        The (candidate, reference) pairs go to the IK in batches of :data:`SEARCH_BATCH_PAIRS` pairs, then all the
        rest: the selected candidate with the configured pose reference alone (the usual case ends there), the
        next few, then every other pair at once. Each path's IK is independent of the others in its batch (bit
        for bit): the answer of trying pairs one by one, in a fraction of the time (``bench_feasibility.py``)."""
        cfg = self.config
        order = self._order(plan, len(candidates))
        moving_world = moving_cup + cup_centre
        try:  # the bottle's own vertical axis: its visible half-shell's centroid lies off it
            bottle_xy, bottle_radius = g.vertical_axis_xy(moving_world)
        except g.GeometryError:
            bottle_xy, bottle_radius = moving_world.mean(axis=0)[:2], np.inf
        # the held object's radius, at most the cloud's own horizontal extent
        bottle_radius = min(float(bottle_radius),
                            float(np.linalg.norm(moving_world[:, :2] - moving_world[:, :2].mean(axis=0), axis=1).max()))
        axis_xy = arm_state.T_base_tool[:2, 3].copy() if cfg.feasibility_spin_axis == "tool" else bottle_xy
        target_world = np.asarray(target_cup, dtype=np.float64) + cup_centre
        # a generated, not quite rigid, track reads differently with either pose estimate;
        # either is its motion
        references = [cfg.pose_reference] + [r for r in POSE_REFERENCES if r != cfg.pose_reference]
        pairs = [(tried, int(index), reference) for tried, index in enumerate(order, start=1) for reference in references]

        tracks = {plan.index: plan}  # one selected (smoothed, corrected) track per candidate, either reference

        def path(index: int, reference: str):
            if index == plan.index and reference == cfg.pose_reference:
                return plan, poses, reference
            if index in tracks:  # the same track, the other pose estimate
                plan_i = dataclasses.replace(tracks[index], poses=g.poses_from_track(tracks[index].track, reference))
            else:
                plan_i = tracks[index] = self.select(candidates, target_cup, stats, index, reference, plan.features)
            return plan_i, self.execution_poses(plan_i, moving_cup, target_cup, pour_point_goal_m, steps, pour_clouds), reference

        # the held bottle's body in the tool frame, kept clear of the obstacle with the arm
        body_tool = None if obstacle is None else carried(body_world, np.linalg.inv(arm_state.T_base_tool))
        follow = functools.partial(self._follow_batch, cup_centre=cup_centre, axis_xy=axis_xy, arm_state=arm_state,
                                   target_world=target_world, held_radius_m=bottle_radius, obstacle=obstacle,
                                   body_tool=body_tool, body_world=body_world)
        best, start = None, 0
        for size in (*SEARCH_BATCH_PAIRS, len(pairs)):
            batch = pairs[start:start + size]
            if not batch:
                break
            start += len(batch)
            for (tried, _, _), attempt in zip(batch, follow([path(index, reference) for _, index, reference in batch])):
                if attempt.feasible:  # a shorter feasible path beats a longer one the arm cannot finish
                    return attempt, tried
                if best is None or attempt.reach > best.reach:
                    best = attempt
        return best, pairs[-1][0]

    def _follow_batch(self, paths, *, cup_centre, axis_xy, arm_state: ArmState, target_world,
                      held_radius_m: float, obstacle=None, body_tool=None, body_world=None) -> list[_Attempt]:
        """IK of the arm's tool along each path's D_world (K_i, 4, 4) and each spin of it about the
        bottle axis (then each spin lifted by each of ``feasibility_lifts_m``, then, with an ``obstacle``,
        each spin lifted over it, :func:`lift_over_cloud`; with a held body, last, the unspun path lifted over
        the cup), all in one :func:`track_ik` batch (paths shorter than the longest are padded with their last
        pose, cut off again); per path the first feasible row, else the one followed longest. ``paths``: (plan,
        poses, pose reference) triples. With ``feasibility_target_clearance_m``, a path also fails where the arm
        comes that close to the target object's cloud ``target_world`` (N, 3), or the held body
        ``arm_state.held_points_tool`` into the cup or the table (:func:`target_clearance_failures`)."""
        cfg = self.config
        Ds, heights, held = [], [], arm_state.held_points_tool
        held_world = None if held is None or cfg.feasibility_target_clearance_m is None else carried(held, arm_state.T_base_tool)
        for _, poses, _ in paths:  # rows: every spin unlifted, then every spin with each lift
            D_world = world_displacements(poses, cup_centre)
            spun = [D_world] + [g.spin_about_axis(D_world, axis_xy, math.radians(a), cfg.feasibility_spin_fraction)
                                for a in cfg.feasibility_spins_deg if a != 0]
            rows = [(D, 0.0) for D in spun] + [(g.lift_over(D, h, math.radians(LIFT_UNTIL_TILT_DEG)), h)
                                               for h in self._lifts_m()[1:] for D in spun]
            if obstacle is not None and body_world is not None:
                rows += [lift_over_cloud(D, body_world, obstacle, cfg.obstacle_clearance_m) for D in spun]
            if held_world is not None:  # last: the held body raised over the cup's rim where it would graze the wall
                rows.append(lift_over_cloud(D_world, held_world, target_world, CUP_LIFT_CLEARANCE_M))
            Ds.append(np.stack([D for D, _ in rows]))
            heights.append([h for _, h in rows])
        lengths = [D.shape[1] for D in Ds]
        K, S = max(lengths), Ds[0].shape[0]
        batch = np.concatenate([np.concatenate([D, np.repeat(D[:, -1:], K - D.shape[1], axis=1)], axis=1) for D in Ds])
        q0, T_tool0 = arm_state.q_rad, arm_state.T_base_tool
        spin_axis = None
        if cfg.feasibility_free_spin:  # the bottle's vertical axis at the first frame, in the tool frame
            T_tool_base = np.linalg.inv(T_tool0)
            spin_axis = (T_tool_base[:3, :3] @ np.array([axis_xy[0], axis_xy[1], T_tool0[2, 3]]) + T_tool_base[:3, 3],
                         T_tool_base[:3, :3] @ np.array([0.0, 0.0, 1.0]))
        min_margin = math.radians(cfg.feasibility_min_margin_deg)
        ik_all = track_ik(self.arm, batch @ T_tool0, q0, tool_offset_from_observation(self.arm, q0, T_tool0),
                          min_margin_rad=min_margin, spin_axis_tool=spin_axis,
                          floor_clearance_m=cfg.feasibility_floor_clearance_m)
        tool_poses = ik_all.tool_poses if spin_axis is not None else batch @ T_tool0
        # a clash counts only before a path's first kinematic failure: the steps from there on
        # are not checked (the padding's steps are, where no failure comes before them)
        failure = first_true(ik_all.failed_steps(min_margin))
        checked = np.arange(K)[None, :] < np.where(failure < 0, K, failure)[:, None]
        clash_all = None if obstacle is None else (  # the arm and the held bottle clear of the scene cloud
            clash_steps(arm_points(self.arm, ik_all.q, tool_poses), obstacle, cfg.obstacle_clearance_m + ARM_LINK_RADIUS_M, checked)
            | clash_steps(carried(body_tool, tool_poses), obstacle, cfg.obstacle_clearance_m, checked))
        if cfg.feasibility_target_clearance_m is not None:
            cup_clash = target_clearance_failures(
                self.arm, ik_all.q, tool_poses[..., :3, 3], target_world, clearance_m=cfg.feasibility_target_clearance_m,
                held_radius_m=held_radius_m, per_step=True, checked=checked, tool_rotations=tool_poses[..., :3, :3],
                finger_clearance_m=cfg.feasibility_finger_clearance_m, held_points_tool=arm_state.held_points_tool)
            clash_all = cup_clash if clash_all is None else clash_all | cup_clash
        attempts = []
        for i, ((plan, poses, reference), D, length) in enumerate(zip(paths, Ds, lengths)):
            rows = slice(i * S, (i + 1) * S)
            ik = ik_all.restricted(rows, length, min_margin)
            if clash_all is not None:
                clash = first_true(clash_all[rows, :length])
                first = np.where((ik.first_failure < 0) | ((clash >= 0) & (clash < ik.first_failure)), clash,
                                 ik.first_failure)
                ik = dataclasses.replace(ik, first_failure=first)
            ok = np.nonzero(ik.feasible)[0]
            if ok.size:
                k, reach = int(ok[0]), len(poses)
            else:
                k = int(np.argmax(ik.first_failure))
                reach = int(ik.first_failure[k])
            D_k = D[k] if spin_axis is None else ik.tool_poses[k] @ np.linalg.inv(T_tool0)  # with the spin the IK chose
            attempts.append(_Attempt(feasible=bool(ok.size), reach=reach, plan=plan, poses=poses, D_world=D_k, ik=ik,
                                     spin_index=k, pose_reference=reference, lift_m=float(heights[i][k])))
        return attempts
