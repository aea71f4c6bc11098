"""A plan executed step by step: open loop (the thesis) or closed loop, and the arm's observed state.

The policy plans (:meth:`ParticleDiffusionPolicy.predict_action_chunk`); a :class:`PlanExecution`
hands out one action per control step. Open loop (``replan_hz`` = 0) replays the plan's
displacements; closed loop reads the clouds and the hand's pose every ``control_hz / replan_hz``
steps and corrects the rest of the plan (:class:`~lerobot_particle.planning.closed_loop.PlanServo`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import torch
from lerobot.utils.constants import OBS_STATE
from torch import Tensor

from ..geometry.transforms import pose_from_position_quaternion
from ..planning import ArmState, PlannerConfig, PlanResult, load_arm
from ..planning.closed_loop import PlanServo, ServoConfig
from .configuration_particle import FULL_TASK_FINGER_CLEARANCE_M, ParticleDiffusionConfig
from .errors import ParticlePolicyError
from .statistics import as_numpy

#: the full task's feasibility search raises a path that fails by up to this much before the tilt
#: (feasibility_lifts_m None): the bottle lifted from the table starts beside the cup, below its rim
FULL_TASK_LIFTS_M = (0.0, 0.04, 0.08)


def planner_config(config) -> PlannerConfig:
    """The planner's settings of a policy config; the full task checks the gripper's fingers
    against the cup (FULL_TASK_FINGER_CLEARANCE_M unless ``feasibility_finger_clearance_m`` says)
    and lifts a path over the cup where it must (FULL_TASK_LIFTS_M unless ``feasibility_lifts_m`` says)."""
    planner = PlannerConfig.from_config(config)
    if config.protocol == "full" and planner.feasibility_finger_clearance_m is None:
        planner = dataclasses.replace(planner, feasibility_finger_clearance_m=FULL_TASK_FINGER_CLEARANCE_M)
    if config.protocol == "full" and planner.feasibility_lifts_m is None:
        planner = dataclasses.replace(planner, feasibility_lifts_m=FULL_TASK_LIFTS_M)
    return planner


def as_cloud_batch(x, key: str) -> Tensor:
    """Clouds (B, n, 3) or one cloud (n, 3), metres, as a finite (B, n >= 3, 3) tensor."""
    if not isinstance(x, Tensor):
        x = torch.as_tensor(np.asarray(x))
    if x.ndim == 2:
        x = x[None]
    if x.ndim != 3 or x.shape[-1] != 3:
        raise ParticlePolicyError(f"{key}: expected (B, N, 3) points (metres), got shape {tuple(x.shape)}")
    if x.shape[1] < 3:
        raise ParticlePolicyError(f"{key}: {x.shape[1]} points; at least 3 are needed (shape {tuple(x.shape)})")
    if not torch.isfinite(x).all():
        raise ParticlePolicyError(f"{key}: non-finite values (NaN or inf)")
    return x


def arm_states(config: ParticleDiffusionConfig, robot_state, batch_size: int) -> list[ArmState | None]:
    """Per scene the observed arm (``observation.state``: tool xyz, quaternion wxyz, the joint
    angles), or None when the feasibility filter is off."""
    if not config.feasibility_arm:
        return [None] * batch_size
    if robot_state is None:
        raise ParticlePolicyError(
            f"feasibility_arm={config.feasibility_arm!r} needs the robot state (observation.state: tool "
            f"xyz, quaternion wxyz, the joint angles); the batch has none. Set --policy.feasibility_arm=null "
            f"to plan without the feasibility filter")
    state = as_numpy(robot_state)
    state = state.reshape(-1, state.shape[-1])
    n = load_arm(config.feasibility_arm, config.feasibility_tool_frame).n_joints
    if state.shape != (batch_size, 7 + n):
        raise ParticlePolicyError(f"{OBS_STATE}: expected ({batch_size}, {7 + n}) (tool xyz, quaternion wxyz, "
                                  f"{n} joint angles of {config.feasibility_arm!r}), got {state.shape}")
    return [ArmState.from_observation_state(s) for s in state]


def tool_poses(batch, batch_size: int) -> list[np.ndarray | None]:
    """The hand's world pose (4, 4) per scene from ``observation.state``; None without an arm
    (no state, or the human env's zeros)."""
    state = batch.get(OBS_STATE)
    if state is None:
        return [None] * batch_size
    state = as_numpy(state).reshape(batch_size, -1)
    if state.shape[1] < 14:
        return [None] * batch_size
    return [ArmState.from_observation_state(s[:14]).T_base_tool
            if np.all(np.isfinite(s[:7])) and np.linalg.norm(s[3:7]) > 0.5 else None for s in state]


class PlanExecution:
    """The actions of one episode's plans, step by step (reset with the policy).

    ``plan_chunk(batch)`` makes the plans (B, K, 7) from an observation and leaves them in
    ``last_plans()``; the execution calls it once (open loop, or closed loop at its first tick).
    """

    def __init__(self, config: ParticleDiffusionConfig, plan_chunk: Callable[..., Tensor],
                 last_plans: Callable[[], list[PlanResult] | None]):
        self.config = config
        self._plan_chunk = plan_chunk
        self._last_plans = last_plans
        self.actions: Tensor | None = None  # (B, K, 7)
        self.calls = 0  # select_action calls since the reset
        self.servos: list[PlanServo] | None = None  # closed loop: one per scene
        self._first_tools: list[np.ndarray | None] = []  # the hand's pose at the first frame, per scene

    @property
    def observation_period(self) -> int:
        """Control steps between the observations the closed loop reads (``control_hz / replan_hz``)."""
        cfg = self.config
        return max(1, round(cfg.control_hz / cfg.replan_hz)) if cfg.replan_hz > 0 else 0

    def next_action(self, batch, **plan_kwargs) -> Tensor:
        """The next step's action (B, 7); see :meth:`ParticleDiffusionPolicy.select_action`.
        ``plan_kwargs`` go to ``plan_chunk`` when this step plans."""
        cfg = self.config
        call = self.calls
        self.calls += 1
        if cfg.replan_hz <= 0:
            if self.actions is None:
                self.actions = self._plan_chunk(batch, **plan_kwargs)
            return self.actions[:, min(call + 1, self.actions.shape[1] - 1)]
        if call == 0:
            self._first_tools = tool_poses(batch, len(self._world_clouds(batch)[0]))
        if self.servos is None:
            if cfg.plan_at_first_tick and call < self.observation_period:
                return self._hold(batch)
            self.actions = self._plan_chunk(batch, **plan_kwargs)
            self.servos = self._start_servos(batch)
        elif call % self.observation_period == 0:
            moving, target = self._world_clouds(batch)
            tools = tool_poses(batch, len(self.servos))
            for servo, cup, bottle, tool in zip(self.servos, target, moving, tools):
                servo.observe(cup, bottle, tool)
        actions = np.stack([servo.next_action() for servo in self.servos])
        return torch.as_tensor(actions, device=self.actions.device)

    @property
    def finished(self) -> bool:
        """Whether every scene's plan has been commanded to its last frame (what follows holds it)."""
        if self.config.replan_hz > 0:
            return self.servos is not None and all(servo.finished for servo in self.servos)
        return self.actions is not None and self.calls >= self.actions.shape[1] - 1

    def _hold(self, batch) -> Tensor:
        """Identity displacements (B, 7): the object stays where it was at the first frame."""
        moving = batch[self.config.moving_key]
        hold = torch.zeros((len(moving), 7), dtype=torch.float32)
        hold[:, 3] = 1.0
        return hold.to(moving.device if isinstance(moving, Tensor) else "cpu")

    def _world_clouds(self, batch) -> tuple[np.ndarray, np.ndarray]:
        cfg = self.config
        for key in (cfg.moving_key, cfg.target_key):
            if key not in batch:
                raise ParticlePolicyError(f"closed loop (replan_hz={cfg.replan_hz}): observation {key!r} missing (have "
                                          f"{sorted(batch)})")
        return (as_numpy(as_cloud_batch(batch[cfg.moving_key], cfg.moving_key)),
                as_numpy(as_cloud_batch(batch[cfg.target_key], cfg.target_key)))

    def _start_servos(self, batch) -> list[PlanServo]:
        """One servo per scene for the plan just made from this observation, which starts where
        the object is now: its motion since the first frame is the hand's observed motion
        (identity without an arm, or when nothing moved yet)."""
        moving, target = self._world_clouds(batch)
        tools = tool_poses(batch, len(moving))
        starts = [tool @ np.linalg.inv(first) if tool is not None and first is not None else None
                  for tool, first in zip(tools, self._first_tools)]
        servo_config = ServoConfig(correct_slip=self.config.servo_correct_slip)
        return [PlanServo(plan.actions, cup, bottle, tool, servo_config, start_displacement=start)
                for plan, cup, bottle, tool, start in zip(self._last_plans(), target, moving, tools, starts)]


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
        cfg = self.config
        if not cfg.feasibility_arm:
            return None
        from ..planning.feasibility import tool_offset_from_observation, track_ik
        from ..planning.grasp import GRASP_FLOOR_CLEARANCE_M

        arm = load_arm(cfg.feasibility_arm, cfg.feasibility_tool_frame)
        q = q[:arm.n_joints]
        T_frame_tool = tool_offset_from_observation(arm, q, T_tool)

        def reachable(path: np.ndarray) -> bool:
            ik = track_ik(arm, path[None, ::2], q, T_frame_tool, floor_clearance_m=GRASP_FLOOR_CLEARANCE_M)
            return bool(ik.feasible[0])
        return reachable

    def _start(self, batch):
        from ..planning import grasp as g

        cfg = self.config
        moving = as_numpy(as_cloud_batch(batch[cfg.moving_key], cfg.moving_key))
        target = as_numpy(as_cloud_batch(batch[cfg.target_key], cfg.target_key))
        state = self._state(batch)
        style = cfg.grasp_style or g.GRASP_STYLES.get(cfg.feasibility_arm or "", "side")
        self.queues, self.grasps, self.bottles, self.low_z = [], [], [], []
        self.first_moving = moving
        close_steps = max(1, round(g.CLOSE_S / self.dt_s))
        for b in range(len(moving)):
            arm = ArmState.from_observation_state(state[b, :7])
            bottle = g.standing_bottle(moving[b], cfg.table_z_m)
            self.bottles.append(bottle)
            self.low_z.append(float(np.percentile(moving[b][:, 2], LOW_POINTS_PERCENTILE)))
            choice = g.choose_grasp(bottle, target[b], style, self.dt_s, arm.T_base_tool,
                                    self._reachable(state[b, 7:], arm.T_base_tool), strict=False)
            self.grasps.append(choice)
            acts = [_tcp_actions(choice.approach, 0.0), _tcp_actions(choice.T_world_tcp[None], 1.0).repeat(close_steps, 0)]
            self.queues.append(list(np.concatenate(acts)))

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
        actions = list(as_numpy(self._plan_chunk(plan_batch, chain=labels, **plan_kwargs)))  # per scene (K, 7) displacements
        plans = list(self._last_plans() or [])
        first = not self.T_closed
        if not first:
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

    def _or_other_plans(self, plan_batch, state, labels, actions, plans, **plan_kwargs):
        """Where the arm cannot follow the plan made from the bottle as it is seen in the hand (its
        first stage infeasible): the plan made from the standing bottle's first cloud carried by
        the hand since the closing, if the arm can follow that one (``pour_views``: "seen" or
        "carried"; the views differ: the hand hides part of the lifted bottle). Where neither
        view has a feasible candidate, M new candidates are drawn for each view in turn, at most
        ``full_task_redraws`` times (``plan_draws``: the draw the plan came from, 1 the first).
        The non-learned reference draws the same candidates every time: it is not drawn again."""
        def infeasible(plan) -> bool:
            f = plan.stages[0].feasibility if plan.stages else plan.feasibility
            return f is not None and not f.feasible

        self.pour_views = ["seen"] * len(actions)
        self.plan_draws = [1] * len(actions)
        if len(plans) != len(actions) or not any(infeasible(p) for p in plans):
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
            if not any(infeasible(p) for p in plans):
                break
            again = as_numpy(self._plan_chunk(views[view], chain=labels, **plan_kwargs))
            for b, plan in enumerate(self._last_plans() or []):
                if infeasible(plans[b]) and not infeasible(plan):
                    actions[b], plans[b], self.pour_views[b], self.plan_draws[b] = again[b], plan, view, draw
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
            self._start(batch)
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
