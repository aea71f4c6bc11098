"""The full task (``protocol="full"``, gym_pour's Pour*Full-v0): grasp the bottle where it stands,
pick, pour and place it, set it down and let go (docs/policy.md, "The full task").

:class:`FullTaskExecution` hands out one action (B, 8) per control step: the TCP's world pose
and the gripper command. The grasp is chosen from the first cloud (planning/grasp.py) by
previewing the pick and the pour from each candidate; the plans' displacements of the bottle
are executed through the hand's pose measured after closing.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import torch
from lerobot.utils.constants import OBS_STATE
from torch import Tensor

from ..geometry.transforms import pose_from_position_quaternion
from ..planning import ArmState, PlanResult, load_arm
from .configuration_particle import ParticleDiffusionConfig
from .errors import ParticlePolicyError
from .execution import as_cloud_batch
from .statistics import as_numpy

#: the full task previews the pick and the pour from at most this many grasp candidates (with
#: ``feasibility_arm``) and takes the first whose plans the arm can follow (1: no preview)
FULL_TASK_GRASP_PREVIEWS = 4
#: the full task's plans: the thesis' three action labels, executed in turn as two chains, planned
#: in turn, each from the observation after the one before: the pick from the
#: grasp, the pour and the place from the bottle seen lifted in the hand (as the lifted protocol
#: sees it; a pour conditioned on the pick's predicted cloud first headed down toward the table)
FULL_TASK_PLANS = (("pick",), ("pour", "place"))
#: the full task reads a fresh observation every this many control steps (the env's ``obs_every``):
#: the first, and the first after the gripper closed, which the plan is made from
FULL_TASK_OBSERVATION_PERIOD = 5
#: seconds from the plan's last frame to the set-down pose
SET_DOWN_S = 0.8
#: the bottle cloud's "lowest points" (percentile of z) that the set-down's height is read from
LOW_POINTS_PERCENTILE = 2.0
#: the set-down follows the observed bottle by at most this much (m) up or down from the plan
MAX_SET_DOWN_CORRECTION_M = 0.03
#: the place keeps the bottle's base this far (m) over the table; the set-down, which reads where
#: the bottle is in the fingers from its cloud, lowers it the rest of the way (a bottle that slid
#: a few millimetres down in the grasp was pushed into the table at the place's end)
PLACE_CLEARANCE_M = 0.02


def above_table(D: np.ndarray, bottle, table_z_m: float) -> np.ndarray:
    """The displacements D (K, 4, 4) of a bottle that stood as ``bottle``
    (planning.grasp.StandingBottle), each raised where it would take the lowest point of the
    base's rim below ``table_z_m`` (the model's place may end a centimetre into the table: the
    held bottle would be pushed into it; the set-down then puts it on the table)."""
    a = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)
    rim = bottle.base_m + bottle.radius_m * np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)  # (16, 3)
    lowest = (np.einsum("kij,rj->kri", D[:, :3, :3], rim) + D[:, None, :3, 3])[..., 2].min(axis=1)  # (K,)
    out = D.copy()
    out[:, 2, 3] += np.maximum(0.0, table_z_m - lowest)
    return out


def retrace_place(D: np.ndarray, stage_lengths, executed: np.ndarray | None = None) -> np.ndarray:
    """The place that the arm can follow when none of the model's can (the planner found no
    feasible place candidate): D (K, 4, 4), the bottle's displacements of a chain that ends with
    the place, up to the place, then back along them and along ``executed`` (K0, 4, 4), what was
    executed before this chain, to the first frame, which puts the bottle back where it stood.
    ``stage_lengths``: the frames of each stage's plan; D has them chained (each stage after
    the first without its first frame)."""
    n_before = sum(stage_lengths[:-1]) - (len(stage_lengths) - 2)
    ahead = D[:n_before]
    back = ahead if executed is None else np.concatenate([executed, ahead])
    return np.concatenate([ahead, back[::-1][1:]])


def _tcp_actions(poses: np.ndarray, gripper: float) -> np.ndarray:
    """(K, 8) actions: TCP poses (K, 4, 4) as xyz + quaternion wxyz, then the gripper command."""
    from ..geometry.transforms import matrix_to_quaternion_wxyz

    P = np.asarray(poses, dtype=np.float64)
    out = np.empty((len(P), 8), dtype=np.float32)
    out[:, :3] = P[:, :3, 3]
    out[:, 3:7] = matrix_to_quaternion_wxyz(P[:, :3, :3])
    out[:, 7] = gripper
    return out


def _first_stage_feasibility(plan):
    """The arm check of a plan's first stage (the chain's; the plan's own without stages), or None."""
    return plan.stages[0].feasibility if plan.stages else plan.feasibility


def _infeasible(plan) -> bool:
    """Whether the arm cannot follow the plan's first stage (False without an arm check)."""
    f = _first_stage_feasibility(plan)
    return f is not None and not f.feasible


class FullTaskExecution:
    """The full task (``protocol="full"``, gym_pour's Pour*Full-v0): per scene, from the first
    observation a grasp chosen from the bottle's cloud (:func:`~lerobot_particle.planning.grasp.choose_grasp`),
    the approach, the gripper closing; then the plans of :data:`FULL_TASK_PLANS` (the pick from the
    observation after closing, the pour and the place from the one after the pick), executed by the hand as the plan's
    displacements D_t of the bottle applied to the hand's pose measured after closing
    (TCP_t = D_t · TCP_closed: the grasp that the closing produced, not the one that was aimed
    at), the bottle set down upright on the table, released, and the hand backed out.

    Actions (B, 8): the TCP's world pose (xyz m, quaternion wxyz) and the gripper command
    (0 open, 1 closed)."""

    def __init__(self, config: ParticleDiffusionConfig, plan_chunk: Callable[..., Tensor],
                 last_plans: Callable[[], list[PlanResult] | None]):
        self.config = config
        self._plan_chunk = plan_chunk
        self._last_plans = last_plans
        self.queues: list[list[np.ndarray]] | None = None  # per scene: the actions still to send
        # "grasp" (approach and close), then the last label of each of FULL_TASK_PLANS as it runs,
        # then "release" (set down, open, back out)
        self.stage = "grasp"
        self.grasps: list = []  # planning.grasp.GraspChoice per scene
        self.T_closed: list[np.ndarray] = []  # the hand's pose when the plan was made, per scene
        self.D_end: list[np.ndarray] = []  # the bottle's displacement from where it stood at the plan's end, per scene
        self.executed: list[np.ndarray] = []  # per scene: the displacements (K, 4, 4) queued so far, from where it stood
        self.place_sources: list = []  # per scene: "model" (the place as planned), "retrace", None (not yet)
        self.pour_views: list[str] = []  # per scene: the pour planned from the bottle "seen" in the hand, or "carried"
        self.plan_draws: list[int] = []  # per scene: which draw of M candidates the pour's plan came from
        self.previewed: list[dict] = []  # per scene: the chosen grasp's previewed plans {"pick"/"pour": (D7, plan, ok)}
        self.pick_sources: list[str] = []  # per scene: the pick executed "preview" (planned before closing) or "planned"
        self.first_moving = None  # the bottle's clouds (B, n, 3) at the first observation, standing
        self.bottles: list = []  # planning.grasp.StandingBottle per scene, from the first observation
        self.low_z: list[float] = []  # the bottle cloud's lowest points (LOW_POINTS_PERCENTILE, m) standing
        self.calls = 0
        self.servos = None  # the closed loop's (not used by the full task)
        self._last: dict[int, np.ndarray] = {}  # per scene: the last action sent (held once its queue is empty)

    @property
    def dt_s(self) -> float:
        return 1.0 / self.config.control_hz

    def _state(self, batch) -> np.ndarray:
        state = batch.get(OBS_STATE)
        if state is None:
            raise ParticlePolicyError(f"protocol='full' needs the robot state ({OBS_STATE}: tool xyz, quaternion wxyz, "
                                      f"the joint angles, the gripper opening); the batch has none")
        return as_numpy(state).reshape(-1, as_numpy(state).shape[-1]).astype(np.float64)

    def _reachable(self, q: np.ndarray, T_tool: np.ndarray):
        """The arm's IK check of an approach path (None without ``feasibility_arm``)."""
        track = self._tracker(q, T_tool)
        return None if track is None else (lambda path: bool(track(path[::2]).feasible[0]))

    def _tracker(self, q: np.ndarray, T_tool: np.ndarray):
        """path (K, 4, 4) -> the arm's TrackIK along it from joints ``q`` at the hand's pose
        ``T_tool`` (None without ``feasibility_arm``)."""
        cfg = self.config
        if not cfg.feasibility_arm:
            return None
        from ..planning.feasibility import tool_offset_from_observation, track_ik
        from ..planning.grasp import GRASP_FLOOR_CLEARANCE_M

        arm = load_arm(cfg.feasibility_arm, cfg.feasibility_tool_frame)
        q = q[:arm.n_joints]
        T_frame_tool = tool_offset_from_observation(arm, q, T_tool)
        return lambda path: track_ik(arm, path[None], q, T_frame_tool, floor_clearance_m=GRASP_FLOOR_CLEARANCE_M)

    def _start(self, batch, **plan_kwargs):
        from ..planning import grasp as g

        cfg = self.config
        moving = as_numpy(as_cloud_batch(batch[cfg.moving_key], cfg.moving_key))
        target = as_numpy(as_cloud_batch(batch[cfg.target_key], cfg.target_key))
        state = self._state(batch)
        style = cfg.grasp_style or g.GRASP_STYLES.get(cfg.feasibility_arm or "", "side")
        self.queues, self.grasps, self.bottles, self.low_z = [], [], [], []
        self.first_moving = moving
        close_steps = max(1, round(g.CLOSE_S / self.dt_s))
        candidates = []
        for b in range(len(moving)):
            arm = ArmState.from_observation_state(state[b, :7])
            bottle = g.standing_bottle(moving[b], cfg.table_z_m)
            self.bottles.append(bottle)
            self.low_z.append(float(np.percentile(moving[b][:, 2], LOW_POINTS_PERCENTILE)))
            reachable = self._reachable(state[b, 7:], arm.T_base_tool)
            found, dropped = g.grasp_candidates(bottle, target[b], style, self.dt_s, arm.T_base_tool, reachable,
                                                limit=FULL_TASK_GRASP_PREVIEWS if cfg.feasibility_arm else 1)
            candidates.append(found or [g.preferred_grasp_anyway(bottle, target[b], style, self.dt_s, arm.T_base_tool,
                                                                 dropped)])
        self.grasps = self._preview_pours(batch, state, candidates, **plan_kwargs)
        for choice in self.grasps:
            acts = [_tcp_actions(choice.approach, 0.0), _tcp_actions(choice.T_world_tcp[None], 1.0).repeat(close_steps, 0)]
            self.queues.append(list(np.concatenate(acts)))

    def _preview_pours(self, batch, state: np.ndarray, candidates: list, **plan_kwargs) -> list:
        """Per scene the first grasp candidate whose pick and pour the arm can follow, or the first.

        Candidate k of each scene is previewed as the full task will run it: the hand at the grasp
        (the joints the arm's IK reaches along the approach), the pick planned from the standing
        bottle, then the pour and the place from where that pick leaves the bottle, hand and
        joints (the planner's feasibility search each time, with the bottle's body carried by the
        hand). The chosen candidate's plans are kept (``previewed``): its pick is executed, its
        pour is the last resort of the re-plan after the pick (:meth:`_or_other_plans`)."""
        cfg = self.config
        chosen = [None] * len(candidates)
        previews = [[] for _ in candidates]
        kept = [[] for _ in candidates]  # per scene, per candidate previewed: {"pick": (D7, plan, ok), "pour": ...}
        rounds = min(FULL_TASK_GRASP_PREVIEWS, max(len(c) for c in candidates)) if cfg.feasibility_arm else 0
        moving0 = as_numpy(as_cloud_batch(batch[cfg.moving_key], cfg.moving_key)).astype(np.float64)
        for k in range(rounds):
            need = [b for b, c in enumerate(candidates) if chosen[b] is None and k < len(c)]
            if not need:
                break
            grasp_state, ok = state.copy(), np.ones(len(candidates), dtype=bool)
            for b, found in enumerate(candidates):
                choice = found[min(k, len(found) - 1)]
                ik = self._tracker(state[b, 7:], ArmState.from_observation_state(state[b, :7]).T_base_tool)(choice.approach)
                ok[b] = bool(ik.feasible[0])
                n = ik.q.shape[-1]
                grasp_state[b, :7] = _tcp_actions(choice.T_world_tcp[None], 0.0)[0, :7]
                grasp_state[b, 7:7 + n] = ik.q[0, -1]
            moving, held, arm_state = moving0, [bottle.body_points_m for bottle in self.bottles], grasp_state[:, :7 + n]
            results = [{} for _ in candidates]
            for name, labels in (("pick", FULL_TASK_PLANS[0]), ("pour", FULL_TASK_PLANS[1])):
                plan_batch = {**batch, cfg.moving_key: torch.as_tensor(moving, dtype=torch.float32),
                              OBS_STATE: torch.as_tensor(arm_state, dtype=torch.float32)}
                D7 = as_numpy(self._plan_chunk(plan_batch, chain=labels, **{**plan_kwargs, "held_points_world": held}))
                plans = self._last_plans() or []
                moving, held, arm_state = moving.copy(), list(held), arm_state.copy()
                for b, plan in enumerate(plans):
                    f = _first_stage_feasibility(plan)
                    stage_ok = not _infeasible(plan)
                    ok[b] &= stage_ok
                    results[b][name] = (D7[b], plan, stage_ok)
                    D = pose_from_position_quaternion(D7[b, -1, :3], D7[b, -1, 3:7])
                    moving[b] = moving[b] @ D[:3, :3].T + D[:3, 3]
                    held[b] = held[b] @ D[:3, :3].T + D[:3, 3]
                    arm_state[b, :7] = _tcp_actions((D @ ArmState.from_observation_state(arm_state[b, :7]).T_base_tool)[None],
                                                    0.0)[0, :7]
                    if f is not None:
                        arm_state[b, 7:] = f.q_end
            for b in need:
                previews[b].append((math.degrees(candidates[b][k].yaw_rad), bool(ok[b])))
                kept[b].append(results[b])
                if ok[b]:
                    chosen[b] = k
        self.previewed = [kept[b][chosen[b] or 0] if kept[b] else {} for b in range(len(candidates))]
        return [dataclasses.replace(found[chosen[b] or 0], previews=tuple(previews[b]))
                for b, found in enumerate(candidates)]

    def _plan_task(self, batch, labels, **plan_kwargs):
        """Plan ``labels`` (one of FULL_TASK_PLANS) from this observation and queue the hand's path:
        TCP_t = D_t · TCP_now, D_t the plan's displacements of the bottle (the first plan's
        TCP_now is the pose the closing produced)."""
        cfg = self.config
        state = self._state(batch)
        n = load_arm(cfg.feasibility_arm, cfg.feasibility_tool_frame).n_joints if cfg.feasibility_arm else None
        plan_batch = dict(batch)
        if n is not None:  # the planner's arm state: tool pose and joints, without the gripper opening
            plan_batch[OBS_STATE] = torch.as_tensor(state[:, :7 + n], dtype=torch.float32)
        plan_kwargs = {**plan_kwargs, "held_points_world": self._held_bodies(state)}
        first = not self.T_closed
        # the pick: the one previewed for the chosen grasp where the arm can follow it, else planned now
        previewed = [p.get("pick") if first and p.get("pick", (None, None, False))[2] else None
                     for p in self.previewed] if self.previewed else [None] * len(state)
        if all(p is not None for p in previewed):
            actions, plans = [p[0] for p in previewed], [p[1] for p in previewed]
        else:
            actions = list(as_numpy(self._plan_chunk(plan_batch, chain=labels, **plan_kwargs)))  # per scene (K, 7)
            plans = list(self._last_plans() or [])
            for b, p in enumerate(previewed):
                if p is not None:
                    actions[b], plans[b] = p[0], p[1]
        if first:
            self.pick_sources = ["preview" if p is not None else "planned" for p in previewed]
        else:
            actions, plans = self._or_other_plans(plan_batch, state, labels, actions, plans, **plan_kwargs)
        for b, D7 in enumerate(actions):
            H = ArmState.from_observation_state(state[b, :7]).T_base_tool
            if first:
                self.T_closed.append(H)
                self.executed.append(np.eye(4)[None])
                self.place_sources.append(None)
                self.D_end.append(None)
            # the bottle's displacements from where it stood (it is rigid in the hand since the closing)
            D = np.stack([pose_from_position_quaternion(a[:3], a[3:7]) for a in D7]) @ H @ np.linalg.inv(self.T_closed[b])
            stages = plans[b].stages if b < len(plans) else ()
            if labels[-1] == "place":
                self.place_sources[b] = "model"
                if len(stages) == len(labels) and stages[-1].feasibility is not None \
                        and not stages[-1].feasibility.feasible:
                    D = retrace_place(D, [len(s.poses_world) for s in stages], self.executed[b])
                    self.place_sources[b] = "retrace"
            clearance = PLACE_CLEARANCE_M if labels[-1] == "place" else 0.0
            D = above_table(D, self.bottles[b], cfg.table_z_m + clearance)
            self.executed[b] = np.concatenate([self.executed[b], D[1:]])
            self.D_end[b] = D[-1]
            self.queues[b] = list(_tcp_actions((D @ self.T_closed[b])[1:], 1.0))
        self.stage = labels[-1]

    def _held_bodies(self, state: np.ndarray) -> list[np.ndarray]:
        """Per scene the bottle's body (H, 3) now, world frame: where it stood
        (:attr:`~lerobot_particle.planning.grasp.StandingBottle.body_points_m`), carried by the hand
        since the closing (the hand's pose now against the one the closing left; before it: standing)."""
        out = []
        for b, bottle in enumerate(self.bottles):
            X = np.eye(4)
            if b < len(self.T_closed):
                X = ArmState.from_observation_state(state[b, :7]).T_base_tool @ np.linalg.inv(self.T_closed[b])
            out.append(bottle.body_points_m @ X[:3, :3].T + X[:3, 3])
        return out

    def _or_other_plans(self, plan_batch, state, labels, actions, plans, **plan_kwargs):
        """Where the arm cannot follow the plan made from the bottle as it is seen in the hand (its
        first stage infeasible): the plan made from the standing bottle's first cloud carried by
        the hand since the closing, if the arm can follow that one (``pour_views``: "seen" or
        "carried"; the views differ: the hand hides part of the lifted bottle). Where neither
        view has a feasible candidate, M new candidates are drawn for each view in turn, at most
        ``full_task_redraws`` times (``plan_draws``: the draw the plan came from, 1 the first); where
        none is feasible then, the pour previewed with the grasp, if the arm could follow it from
        where the executed (previewed) pick leaves it (``pour_views``: "preview").
        The non-learned reference draws the same candidates every time: it is not drawn again."""
        self.pour_views = ["seen"] * len(actions)
        self.plan_draws = [1] * len(actions)
        if len(plans) != len(actions) or not any(_infeasible(p) for p in plans):
            return actions, plans
        cfg = self.config
        carried = []
        for b, cloud in enumerate(self.first_moving):
            X = ArmState.from_observation_state(state[b, :7]).T_base_tool @ np.linalg.inv(self.T_closed[b])
            carried.append(cloud @ X[:3, :3].T + X[:3, 3])
        moving = plan_batch[cfg.moving_key]
        like = moving if isinstance(moving, Tensor) else torch.as_tensor(np.asarray(moving))
        views = {"seen": plan_batch,
                 "carried": {**plan_batch, cfg.moving_key: torch.as_tensor(np.stack(carried), dtype=like.dtype)}}
        draws = 1 + (cfg.full_task_redraws if cfg.generator == "diffusion" else 0)
        tries = [("carried", 1)] + [(view, draw) for draw in range(2, draws + 1) for view in views]
        for view, draw in tries:
            if not any(_infeasible(p) for p in plans):
                break
            again = as_numpy(self._plan_chunk(views[view], chain=labels, **plan_kwargs))
            for b, plan in enumerate(self._last_plans() or []):
                if _infeasible(plans[b]) and not _infeasible(plan):
                    actions[b], plans[b], self.pour_views[b], self.plan_draws[b] = again[b], plan, view, draw
        for b, previewed in enumerate(self.previewed):  # the last resort: the pour previewed with the grasp
            pour = previewed.get("pour")
            if _infeasible(plans[b]) and pour is not None and pour[2] and self.pick_sources[b] == "preview":
                actions[b], plans[b], self.pour_views[b] = pour[0], pour[1], "preview"
        return actions, plans

    def _set_down(self, batch):
        """From the observation after the plan's last frame: per scene the bottle set down
        upright on the table, released, the hand backed out (:meth:`set_down_path`)."""
        cfg = self.config
        moving = as_numpy(as_cloud_batch(batch[cfg.moving_key], cfg.moving_key))
        state = self._state(batch)
        for b in range(len(moving)):
            self.queues[b] = list(self.set_down_path(b, moving[b], state[b]))
        self.stage = "release"

    def set_down_path(self, b: int, bottle_points_m: np.ndarray, state: np.ndarray) -> np.ndarray:
        """Actions (K, 8) of scene ``b`` from where its hand is now: down to the set-down pose
        (the plan's last bottle pose made upright, its base PLACE_HEIGHT_M above the table,
        :func:`~lerobot_particle.planning.grasp.set_down_pose`), the gripper opening, then the
        first retreat the arm's IK follows (:func:`~lerobot_particle.planning.grasp.retreat_paths`).

        The bottle's height comes from its cloud, not the plan: the cloud's lowest points against
        where they were when it stood on the table, so that a bottle that slid in the fingers is
        still set down, not pushed into the table."""
        from ..planning import grasp as g

        cfg = self.config
        H = self.T_closed[b]
        D = self.D_end[b]
        bottle = self.bottles[b]
        B0 = np.eye(4)
        B0[:3, 3] = bottle.base_m
        down = g.set_down_pose(D @ B0, cfg.table_z_m)
        H_down = down @ np.linalg.inv(B0) @ H
        planned_low_z = self.low_z[b] + (D @ B0)[2, 3] - B0[2, 3]  # where the plan has the lowest points now
        observed_low_z = float(np.percentile(np.asarray(bottle_points_m)[:, 2], LOW_POINTS_PERCENTILE))
        H_down[2, 3] += float(np.clip(planned_low_z - observed_low_z, -MAX_SET_DOWN_CORRECTION_M,
                                      MAX_SET_DOWN_CORRECTION_M))
        arm = ArmState.from_observation_state(state[:7])
        set_down = g.min_jerk_path([arm.T_base_tool, H_down], [SET_DOWN_S], self.dt_s)
        release = np.repeat(H_down[None], max(1, round(g.RELEASE_S / self.dt_s)), axis=0)
        reachable = self._reachable(state[7:], arm.T_base_tool)
        retreats = g.retreat_paths(H_down, self.dt_s)
        retreat = next((r for r in retreats if reachable is None or reachable(np.concatenate([set_down, r]))),
                       retreats[-1])
        return np.concatenate([_tcp_actions(set_down, 1.0), _tcp_actions(release, 0.0), _tcp_actions(retreat, 0.0)])

    def next_action(self, batch, **plan_kwargs) -> Tensor:
        """The next step's action (B, 8). The plan waits, the grasp closed, for the first fresh
        observation after the closing, and the set-down for the first after the plan's last
        frame (every FULL_TASK_OBSERVATION_PERIOD steps)."""
        call = self.calls
        self.calls += 1
        if self.queues is None:
            self._start(batch, **plan_kwargs)
        fresh = call % FULL_TASK_OBSERVATION_PERIOD == 0
        if fresh and all(len(q) == 0 for q in self.queues):
            done = [plan[-1] for plan in FULL_TASK_PLANS]
            if self.stage == FULL_TASK_PLANS[-1][-1]:
                self._set_down(batch)
            elif self.stage == "grasp" or self.stage in done:
                nxt = 0 if self.stage == "grasp" else done.index(self.stage) + 1
                self._plan_task(batch, FULL_TASK_PLANS[nxt], **plan_kwargs)
        out = []
        for b, q in enumerate(self.queues):
            if q:
                self._last[b] = q.pop(0)
            out.append(self._last[b])
        return torch.as_tensor(np.stack(out))

    @property
    def finished(self) -> bool:
        """Whether every scene's task was commanded to its end (the hand backed out)."""
        return self.stage == "release" and self.queues is not None and all(len(q) == 0 for q in self.queues)
