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

from .. import geometry as g
from ..planning import ArmState, PlannerConfig, PlanResult, load_arm
from ..planning.closed_loop import PlanServo, ServoConfig
from ..planning.obstacles import held_body_points
from .amount import CAMERA_KEY, DEPTH_KEY, REQUEST_KEY, CupWatch, depth_points, pour_requests
from .configuration_particle import FULL_TASK_FINGER_CLEARANCE_M, ParticleDiffusionConfig
from .errors import ParticlePolicyError
from .statistics import as_numpy

#: the full task's feasibility search raises a path that fails by up to this much before the tilt
#: (feasibility_lifts_m None): the bottle lifted from the table starts beside the cup, below its rim
FULL_TASK_LIFTS_M = (0.0, 0.04, 0.08)


def planner_config(config, obstacle: bool = False) -> PlannerConfig:
    """The planner's settings of a policy config; the full task checks the gripper's fingers
    against the cup (FULL_TASK_FINGER_CLEARANCE_M unless ``feasibility_finger_clearance_m`` says)
    and lifts a path over the cup where it must (FULL_TASK_LIFTS_M unless ``feasibility_lifts_m`` says).
    With something in the way (``obstacle``) that it keeps clear of, a path may be lifted over it
    (OBSTACLE_LIFTS_M, unless ``feasibility_lifts_m`` says)."""
    planner = PlannerConfig.from_config(config)
    clearance = planner.obstacle_clearance_m
    if clearance is not None and (isinstance(clearance, bool) or not isinstance(clearance, int | float) or clearance <= 0):
        raise ParticlePolicyError(f"obstacle_clearance_m: expected metres > 0 (e.g. 0.02) or None (nothing kept clear), "
                                  f"got {clearance!r}")
    if obstacle and clearance is not None and planner.feasibility_lifts_m is None:
        planner = dataclasses.replace(planner, feasibility_lifts_m=OBSTACLE_LIFTS_M)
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


def arm_states(config: ParticleDiffusionConfig, robot_state, batch_size: int,
               held_points_world=None, moving_world=None) -> list[ArmState | None]:
    """Per scene the observed arm (``observation.state``: tool xyz, quaternion wxyz, the joint
    angles), or None when the feasibility filter is off; ``held_points_world``: per scene the held
    object's body (H, 3) now, world frame, or None, kept in the tool frame (``held_points_tool``).
    The lifted protocol holds the object from the first frame: without ``held_points_world`` its
    body is the upright cylinder of its cloud ``moving_world`` (B, n, 3) (:func:`held_body_points`)."""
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
    arms = [ArmState.from_observation_state(s) for s in state]
    if held_points_world is None and moving_world is not None and config.protocol == "lifted":
        held_points_world = [held_body_points(cloud) for cloud in moving_world]
    for b, held in enumerate(held_points_world or []):
        if held is not None:
            T_tool_base = np.linalg.inv(arms[b].T_base_tool)
            arms[b] = dataclasses.replace(arms[b], held_points_tool=np.asarray(held, dtype=np.float64)
                                          @ T_tool_base[:3, :3].T + T_tool_base[:3, 3])
    return arms


#: the heights (m) a path may be raised by before the tilt when something stands in the way (a box between
#: the objects is 10 cm high; the lifted protocol's bottle starts 9 cm up)
OBSTACLE_LIFTS_M = (0.05, 0.10)
#: observation keys of the scene cloud (gym_pour's scene_cloud): the points, and how many of them are real
SCENE_POINTS_KEY, SCENE_COUNT_KEY = "observation.scene_points", "observation.scene_points_count"


def scene_obstacles(batch, batch_size: int) -> list[np.ndarray | None] | None:
    """Per scene what stands in the way: the first ``observation.scene_points_count`` points (M, 3) of
    ``observation.scene_points`` (world frame, m), None for a scene with none; None without the keys."""
    if SCENE_POINTS_KEY not in batch:
        return None
    points = as_numpy(batch[SCENE_POINTS_KEY]).reshape(batch_size, -1, 3)
    if SCENE_COUNT_KEY not in batch:
        raise ParticlePolicyError(f"{SCENE_POINTS_KEY} comes without {SCENE_COUNT_KEY}, how many of its points are real "
                                  "(gym_pour: scene_cloud=True gives both)")
    counts = as_numpy(batch[SCENE_COUNT_KEY]).reshape(batch_size).astype(int)
    return [points[b, :counts[b]].astype(np.float64) if counts[b] > 0 else None for b in range(batch_size)]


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


def bottle_frame(points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An upright bottle's opening, axis (up) and base (3,) each, from its cloud (N, 3), world frame, m:
    the base is the cloud's lowest point along the axis, on the axis."""
    opening, axis = g.opening_point(points), g.round_object_axis(points)[1]
    depth = float(np.min((np.asarray(points, dtype=np.float64) - opening) @ axis))
    return opening, axis, opening + depth * axis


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
        self.watches: list[CupWatch | None] = []  # closed loop asked for part of the content: one per scene
        self._first_tools: list[np.ndarray | None] = []  # the hand's pose at the first frame, per scene
        self._first_depth: list[np.ndarray] | None = None  # the cup camera's first frame, per scene
        self._bottle_frames: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # opening, axis, base at the plan's frame
        self._cut_pivots: list[float] = []  # per scene, m from the opening down the axis (amount_cut_about)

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
            self._first_depth = self._depth_frames(batch)
        if self.servos is None:
            if cfg.plan_at_first_tick and call < self.observation_period:
                return self._hold(batch)
            self.actions = self._plan_chunk(batch, **plan_kwargs)
            self.servos = self._start_servos(batch)
            self.watches = self._start_watches(batch)
        elif call % self.observation_period == 0:
            moving, target = self._world_clouds(batch)
            tools = tool_poses(batch, len(self.servos))
            for servo, cup, bottle, tool in zip(self.servos, target, moving, tools):
                servo.observe(cup, bottle, tool)
            self._watch_the_cups(batch, call / cfg.control_hz)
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

    def _depth_frames(self, batch) -> list[np.ndarray] | None:
        """The cup camera's depth points (H*W, 3) per scene, None when the batch has no cup depth."""
        if DEPTH_KEY not in batch:
            return None
        if CAMERA_KEY not in batch:
            raise ParticlePolicyError(f"{DEPTH_KEY} needs its camera's calibration {CAMERA_KEY} (K, then T_world_cam)")
        depth, cams = as_numpy(batch[DEPTH_KEY]), as_numpy(batch[CAMERA_KEY]).reshape(-1, 25)
        depth = depth.reshape(len(cams), depth.shape[-2], depth.shape[-1])
        return [depth_points(d, c) for d, c in zip(depth, cams)]

    def _start_watches(self, batch) -> list[CupWatch | None]:
        """One watch on the cup per scene asked for part of its content (policy/amount.py); none
        without a request, or for a request of all of it (the thesis' pour)."""
        moving, target = self._world_clouds(batch)
        requests = pour_requests(batch, len(moving))
        if requests is None or all(r.share >= 1.0 for r in requests):
            return [None] * len(moving)
        if self._first_depth is None:
            raise ParticlePolicyError(f"asked for part of the content ({REQUEST_KEY}), the closed loop watches the cup "
                                      f"through {DEPTH_KEY}; the observation has none (gym_pour: cup_depth=True)")
        self._bottle_frames = [bottle_frame(b) for b in moving]
        # the quick turn back's pivot: its distance (m) from the opening down the bottle's axis (0: the opening)
        tools = tool_poses(batch, len(moving)) if self.config.amount_cut_about != "opening" else [None] * len(moving)
        self._cut_pivots = [0.0 if T is None else max(float((opening - T[:3, 3]) @ axis), 0.0)
                            for (opening, axis, _), T in zip(self._bottle_frames, tools)]
        return [None if r.share >= 1.0 else CupWatch(r, cup, first, self.config)
                for r, cup, first in zip(requests, target, self._first_depth)]

    def _watch_the_cups(self, batch, time_s: float) -> None:
        """Each watched scene's verdict on this frame: the plan holds its tilt, goes on, or ends the pour."""
        if not any(self.watches):
            return
        cfg = self.config
        frames = self._depth_frames(batch)
        for b, (watch, servo) in enumerate(zip(self.watches, self.servos)):
            if watch is None or servo.pour_ended_at is not None:
                continue
            verdict = watch.observe(frames[b], time_s)
            servo.holding, servo.backing = verdict == "hold", verdict == "back"
            axis = servo.frame()[:3, :3] @ self._bottle_frames[b][1]
            servo.pace = cfg.amount_slow_pace if axis[2] < np.cos(np.radians(cfg.amount_slow_above_deg)) else 1
            if verdict == "stop":
                cut_steps, back_steps = (max(1, round(s * cfg.control_hz)) for s in (cfg.amount_cut_s, cfg.amount_back_s))
                about_hand = cfg.amount_cut_about == "hand" or axis[2] < 0.0  # hand_past_horizontal: the opening below
                servo.end_pour(*self._bottle_frames[b], np.radians(cfg.amount_cut_deg), cut_steps,
                               np.radians(cfg.amount_back_deg), back_steps, self._cut_pivots[b] if about_hand else 0.0,
                               keep_height=cfg.amount_cut_keeps_height)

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
