"""Closed-loop execution of a plan: the planned object motion servoed on what the camera sees.

The thesis plans once from the first frame and executes open loop (its 6.3 asks for closed
loop). Here the plan is made as before, from the first frame (its candidates, selection and
feasibility search). While it runs, every observation tick re-reads the two clouds and
corrects what is executed, for the two ways the world can differ from the first frame:

- **The cup moved.** The plan is relative to the cup (thesis 4.3.1: the cup frame), so the
  rest of the motion is moved with the cup's observed displacement since the first frame,
  ``A'_k = Tr(Δ) A_k``. The cup's position is the axis of a circle fitted to its cloud
  (:func:`~lerobot_particle.geometry.vertical_axis_xy`): the cloud's centroid moves off the
  cup's axis while the bottle hides part of the cup, the fitted axis hardly does
  (docs/policy.md, "Closed loop").
- **The bottle moved in the hand** (optional, ``ServoConfig.correct_slip``; off by default, its
  estimate is too noisy here, see :class:`ServoConfig`). Its axis and top (:func:`~lerobot_particle.geometry.
  round_object_axis`) are compared with the first frame's. First the cloud is brought back by
  the hand's own motion since the first frame (``observation.state``). That gives the slip
  ``W`` (world frame, at the first frame's hand pose), and ``A'_k = A_k W⁻¹`` puts the slipped
  bottle where the plan wants it. A round bottle's spin about its axis is not seen and does
  not matter. The slip is estimated only while the hand has turned little since the first
  frame, when the camera sees the same side of the bottle; after that it is kept.

A correction below its deadband (perception noise) is ignored. Above it, the correction is
ramped in at a bounded rate. While much of it is still to be applied, the plan waits: its step
index does not advance, so the tilt does not go on beside a cup that has moved.
Actions are ``relative_pose_wxyz`` displacements since the first frame
(:mod:`~lerobot_particle.planning.actions`). Pure numpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .. import geometry as g
from ..geometry.rigid import min_jerk
from ..geometry.transforms import matrix_to_quaternion_wxyz, pose_from_position_quaternion


@dataclass(frozen=True)
class ServoConfig:
    """Deadbands (what perception noise reaches), ramp rates (per control step) and when the
    plan waits; metres and degrees.

    The deadbands sit above the estimates' errors on oracle pours in gym_pour
    (``benchmarks/bench_servo_estimates.py`` writes them to ``docs/results/servo_estimates.json``):
    the cup's fitted axis stays within a few millimetres of the truth even while the bottle hides
    part of the cup. ``correct_slip`` is off by default because the hand hides part of the bottle,
    so the in-hand estimate is as noisy as the slip it would correct, and a falsely detected slip
    moves a good pour off the cup while an open-loop pour tolerates a 1.5 cm / 10 degree slip
    (docs/policy.md, "Closed loop").
    """

    correct_slip: bool = False
    cup_deadband_m: float = 0.005
    slip_deadband_m: float = 0.007
    slip_deadband_deg: float = 5.0
    ramp_m_per_step: float = 0.01
    ramp_deg_per_step: float = 2.0
    wait_above_m: float = 0.01
    wait_above_deg: float = 3.0
    # the hand's rotation since the first frame up to which the bottle's slip is estimated
    slip_until_turn_deg: float = 20.0
    # slip estimates averaged (median) over this many ticks
    slip_window: int = 3


def _matrices(actions: np.ndarray) -> np.ndarray:
    a = np.asarray(actions, dtype=np.float64)
    return np.stack([pose_from_position_quaternion(x[:3], x[3:7]) for x in a])


def _top_point(point: np.ndarray, direction: np.ndarray, top_z: float) -> np.ndarray:
    """Where the axis (point, direction) reaches the height ``top_z``."""
    return point + direction * (top_z - point[2]) / direction[2]


def slip_transform(reference, current) -> np.ndarray:
    """W (4, 4): the rigid motion taking the reference bottle axis to the current one, as
    ``(point, direction, top_z)`` pairs of :func:`~lerobot_particle.geometry.round_object_axis`.
    It turns the axis about its top point, then moves that point, so the opening goes where it
    is seen. The spin about the axis is left out: it cannot be seen."""
    p0, u0, top0 = reference
    p1, u1, top1 = current
    x0, x1 = _top_point(p0, u0, top0), _top_point(p1, u1, top1)
    axis = np.cross(u0, u1)
    s, c = np.linalg.norm(axis), float(np.dot(u0, u1))
    R = g.axis_angle_matrix(axis, math.atan2(s, c)) if s > 1e-9 else np.eye(3)
    W = np.eye(4)
    W[:3, :3] = R
    W[:3, 3] = x1 - R @ x0
    return W


def _step_towards(current: np.ndarray, target: np.ndarray, max_m: float, max_rad: float) -> np.ndarray:
    """A pose (4, 4) at most ``max_m`` and ``max_rad`` from ``current`` on the way to ``target``."""
    out = np.eye(4)
    dt = target[:3, 3] - current[:3, 3]
    n = np.linalg.norm(dt)
    out[:3, 3] = current[:3, 3] + (dt if n <= max_m else dt * max_m / n)
    rel = Rotation.from_matrix(target[:3, :3] @ current[:3, :3].T).as_rotvec()
    angle = np.linalg.norm(rel)
    if angle > max_rad:
        rel = rel * max_rad / angle
    out[:3, :3] = Rotation.from_rotvec(rel).as_matrix() @ current[:3, :3]
    return out


def _distance(A: np.ndarray, B: np.ndarray) -> tuple[float, float]:
    """Translation (m) and rotation (degrees) between two poses."""
    return float(np.linalg.norm(A[:3, 3] - B[:3, 3])), math.degrees(float(g.rotation_angle(A[:3, :3] @ B[:3, :3].T)))


class PlanServo:
    """Executes one scene's plan step by step, corrected by the observations (module docstring).

    ``actions`` (K, 7) ``relative_pose_wxyz`` of the plan; ``cup_cloud0`` / ``bottle_cloud0``
    (n, 3) world-frame clouds of the first frame (the one the plan was made from);
    ``T_tool0`` (4, 4) the hand's pose then, or None without an arm (no slip estimate).
    ``start_displacement`` (4, 4): where that frame's object is relative to the env's first frame
    (None: identity, the plan was made from the first frame; with ``plan_at_first_tick``, what the
    hand moved until the plan's frame); the actions returned are relative to the env's first frame.
    """

    def __init__(self, actions, cup_cloud0, bottle_cloud0, T_tool0=None, config: ServoConfig | None = None,
                 start_displacement=None):
        self.config = config or ServoConfig()
        self._D = _matrices(actions)
        self._start = np.eye(4) if start_displacement is None else np.asarray(start_displacement, dtype=np.float64)
        self._cup0 = g.vertical_axis_xy(cup_cloud0)[0]
        self._T_tool0 = None if T_tool0 is None else np.asarray(T_tool0, dtype=np.float64)
        self._bottle0 = None
        if self._T_tool0 is not None:
            try:
                self._bottle0 = g.round_object_axis(bottle_cloud0)
            except g.GeometryError:
                self._bottle0 = None  # a degenerate first cloud: no slip estimate
        self.step = 0  # the plan's frame being executed
        self.cup_target = np.eye(4)  # Tr(Δ), applied on the left
        self.slip_target = np.eye(4)  # W⁻¹, applied on the right
        self.cup_applied = np.eye(4)
        self.slip_applied = np.eye(4)
        self._slips: list[np.ndarray] = []
        self.waited = 0  # control steps the plan waited for a correction
        # the amount's watch (policy/amount.py): hold the plan's frame (the stream is steady), go back along
        # the plan (it is strong), or advance one frame every ``pace`` control steps (a slow tilt)
        self.holding = False
        self.backing = False
        self.pace = 1
        self._paced = 0
        self.held = 0  # control steps the plan held or went back for the stream
        self.pour_ended_at: int | None = None  # the plan's frame at which end_pour turned the bottle back

    @property
    def finished(self) -> bool:
        return self.step >= len(self._D) - 1

    def observe(self, cup_cloud, bottle_cloud, T_tool=None) -> None:
        """Update the corrections from a new observation (world-frame clouds (n, 3), the hand's
        pose (4, 4) or None). A cloud too small or degenerate to fit leaves its correction as it was."""
        cfg = self.config
        try:
            delta = g.vertical_axis_xy(cup_cloud)[0] - self._cup0
        except g.GeometryError:
            delta = None
        if delta is not None:
            self.cup_target = np.eye(4)
            if np.linalg.norm(delta) > cfg.cup_deadband_m:
                self.cup_target[:2, 3] = delta
        if not cfg.correct_slip or self._bottle0 is None or T_tool is None:
            return
        T_tool = np.asarray(T_tool, dtype=np.float64)
        M = T_tool @ np.linalg.inv(self._T_tool0)  # the hand's motion since the first frame
        if math.degrees(float(g.rotation_angle(M[:3, :3]))) > cfg.slip_until_turn_deg:
            return
        back = (np.asarray(bottle_cloud, dtype=np.float64) - M[:3, 3]) @ M[:3, :3]  # M⁻¹ · points
        try:
            W = slip_transform(self._bottle0, g.round_object_axis(back))
        except g.GeometryError:
            return
        self._slips = ([*self._slips, W])[-cfg.slip_window:]
        rotvecs = np.median([Rotation.from_matrix(w[:3, :3]).as_rotvec() for w in self._slips], axis=0)
        W_med = np.eye(4)
        W_med[:3, :3] = Rotation.from_rotvec(rotvecs).as_matrix()
        W_med[:3, 3] = np.median([w[:3, 3] for w in self._slips], axis=0)
        moved, turned = _distance(W_med, np.eye(4))
        if moved > cfg.slip_deadband_m or turned > cfg.slip_deadband_deg:
            self.slip_target = np.linalg.inv(W_med)
        elif len(self._slips) == cfg.slip_window:
            self.slip_target = np.eye(4)

    def frame(self) -> np.ndarray:
        """The plan's displacement (4, 4) at the frame being executed (before the corrections)."""
        return self._D[self.step]

    def end_pour(self, opening0, axis0, base0, cut_rad: float, cut_steps: int, back_to_rad: float, back_steps: int,
                 pivot_m: float = 0.0, keep_height: bool = False) -> None:
        """End the pour now: the rest of the plan becomes a turn back, first about a point on the bottle's
        axis ``pivot_m`` (m) from its opening toward its base by ``cut_rad`` within ``cut_steps`` control
        steps (fastest at the start: it cuts the stream while the opening stays over the cup; about the
        opening itself, 0, the shoulder of a bottle tilted far past horizontal swings down onto the cup's
        rim, about a point behind it the opening rises out of the stream), then about its base, slowly, to
        ``back_to_rad`` from upright within ``back_steps`` (the opening rises: turned about the
        opening, the base would go down into the table); the plan then holds there. ``keep_height``:
        each frame of the quick cut is also lifted by the larger of the drops of the opening and the
        base below their heights at the stop, so no point of the bottle's axis goes down (turned
        about the opening near or past horizontal, the body swings down onto the cup's rim; lifted, the
        opening rises out of the stream instead). ``opening0``,
        ``axis0`` (up the bottle) and ``base0`` (3,) are the bottle's in the plan's first frame, world frame."""
        D = self._D[self.step]
        axis = D[:3, :3] @ np.asarray(axis0, dtype=np.float64)
        axis /= np.linalg.norm(axis)
        opening = D[:3, :3] @ np.asarray(opening0, dtype=np.float64) + D[:3, 3] - pivot_m * axis
        up = np.array([0.0, 0.0, 1.0])
        tilt = math.acos(float(np.clip(axis @ up, -1.0, 1.0)))
        turn = np.cross(axis, up)
        self.holding = self.backing = False
        self.pace = 1
        self.pour_ended_at = self.step
        if tilt <= back_to_rad or np.linalg.norm(turn) < 1e-9:
            self._D = self._D[:self.step + 1]
            return
        turn /= np.linalg.norm(turn)
        cut = min(cut_rad, tilt - back_to_rad)
        s1 = np.arange(1, cut_steps + 1) / cut_steps
        s2 = np.arange(1, back_steps + 1) / back_steps

        def about(point, angle):
            T = np.eye(4)
            T[:3, :3] = g.axis_angle_matrix(turn, float(angle))
            T[:3, 3] = point - T[:3, :3] @ point
            return T
        cut_frames = [about(opening, a) @ D for a in cut * (1.0 - (1.0 - s1) ** 2)]
        if keep_height:
            ends = [np.asarray(opening0, dtype=np.float64), np.asarray(base0, dtype=np.float64)]
            heights = [float((D[:3, :3] @ p + D[:3, 3])[2]) for p in ends]
            for F in cut_frames:
                F[2, 3] += max(0.0, *(h - float((F[:3, :3] @ p + F[:3, 3])[2]) for p, h in zip(ends, heights)))
        C = cut_frames[-1]
        base_cut = C[:3, :3] @ np.asarray(base0, dtype=np.float64) + C[:3, 3]
        back_frames = [about(base_cut, a) @ C for a in (tilt - back_to_rad - cut) * min_jerk(s2)]
        self._D = np.concatenate([self._D[:self.step + 1], np.stack(cut_frames + back_frames)])

    def next_action(self) -> np.ndarray:
        """The next control step's action (7,) float32: the plan's next frame with the
        corrections ramped in; the plan waits while much of a correction is still to come."""
        cfg = self.config
        max_rad = math.radians(cfg.ramp_deg_per_step)
        self.cup_applied = _step_towards(self.cup_applied, self.cup_target, cfg.ramp_m_per_step, max_rad)
        self.slip_applied = _step_towards(self.slip_applied, self.slip_target, cfg.ramp_m_per_step, max_rad)
        gaps = [_distance(self.cup_applied, self.cup_target), _distance(self.slip_applied, self.slip_target)]
        waiting = any(m > cfg.wait_above_m or d > cfg.wait_above_deg for m, d in gaps)
        if waiting:
            self.waited += 1
        elif self.backing and self.pour_ended_at is None:
            self.held += 1
            self.step = max(self.step - 1, 0)
        elif self.holding:
            self.held += 1
        else:
            self._paced += 1
            if self._paced >= self.pace:
                self._paced = 0
                self.step = min(self.step + 1, len(self._D) - 1)
        A = self.cup_applied @ self._D[self.step] @ self.slip_applied @ self._start
        return np.concatenate([A[:3, 3], matrix_to_quaternion_wxyz(A[:3, :3])]).astype(np.float32)
