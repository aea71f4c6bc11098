"""Perturbations of an episode, as reset options: any policy can be tested on them,
and they are physical and graded as usual.

- ``cup_shift``: the cup slides on the table by ``offset_m`` (m, world x, y) over
  ``duration_s`` (minimum-jerk), starting ``at`` a step or at the tilt onset; it moves in
  MuJoCo (a cup on two kinematically driven slide joints: the grains inside are carried by its
  walls and bottom) and stays there. The observation shows it, ``info["T_world_cup"]`` follows it.
- ``grasp_slip`` (robot envs): the bottle slips in the hand ``at`` a step or at the tilt
  onset: shifted by ``offset_m`` (m, bottle frame) and turned by ``rotation_deg`` (a rotation
  vector in degrees, bottle frame, about the grasp point). The hand-bottle transform changes
  for good and the grains inside the bottle move with it. The arm keeps mapping actions through
  the grasp it started with (the real arm does not sense a slip), so the bottle ends where the
  slipped grasp puts it.
  In the full task (a free bottle held by friction) the slip is physical instead:
  ``{"pad_friction": mu, "at": ...}`` drops the pads' sliding friction to ``mu`` (a wet or oily
  bottle) and the physics decides whether, how far and when the bottle slips; ``offset_m`` and
  ``rotation_deg`` are the lifted protocol's (its bottle is fixed to the hand).
- ``first_frame_noise``: the first observation's depth noise std is ``depth_noise_std`` times
  this factor; later observations have the normal noise.

Tilt onset: the first physics step at which the held bottle's tilt (the angle of its axis to
world up) exceeds ``tilt_deg`` (default TILT_ONSET_DEG), in any env.

Every option is checked at reset (PourEnvError naming the value, the valid range and the fix);
when one is set, every info has ``"perturbations"``: {name: None until it fires, then a dict
describing what happened}.
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from . import scene
from .control import min_jerk
from .errors import PourEnvError
from .grading import in_bottle_mask
from .transforms import inv_T, make_T, mat_to_quat, quat_to_mat, rot_axis, transform_points

NAMES = ("cup_shift", "grasp_slip", "first_frame_noise")

# above the tilt of an upright carry (the human demonstrator's tremor and wrist drift stay
# below ~3 deg, the robots carry upright) and well before grains reach the opening
TILT_ONSET_DEG = 15.0
DEFAULT_CUP_SHIFT_DURATION_S = 0.25
# at most 15 cm: three quarters of the 20 cm grid spacing; from any grid point (with jitter) the
# cup stays on the table (x in [-0.2, 1.1] m, y in [-0.75, 0.75] m)
MAX_CUP_SHIFT_M = 0.15
MAX_CUP_SHIFT_DURATION_S = 2.0
# a slip within the hand: the fingers are 4-7 cm long, and more than 5 cm or 45 deg would take
# the bottle out of them
MAX_SLIP_OFFSET_M = 0.05
MAX_SLIP_ROTATION_DEG = 45.0
MAX_FIRST_FRAME_NOISE = 100.0
#: the full task's slip: the pads' sliding friction may be set up to this (rubber on plastic is about 1)
MAX_PAD_FRICTION = 2.0
#: depth noise std at 1 m (m): 25 x the default 2 mm; beyond it a cloud is noise
MAX_DEPTH_NOISE_STD_M = 0.05
# the cup's slide joints: an armature this large (kg) leaves grains no say in the cup's motion
# (the joints are driven kinematically anyway)
CUP_SLIDE_ARMATURE_KG = 100.0


@dataclasses.dataclass(frozen=True)
class Trigger:
    """When a perturbation fires: at the start of step `step` (0-based), or at the first physics
    step at which the bottle's tilt exceeds `tilt_deg`."""

    step: int | None = None
    tilt_deg: float | None = None

    def describe(self) -> str:
        return f"step {self.step}" if self.step is not None else f"tilt onset ({self.tilt_deg:g} deg)"


@dataclasses.dataclass(frozen=True)
class CupShift:
    offset_m: tuple  # (dx, dy, 0), world frame
    trigger: Trigger
    duration_s: float


@dataclasses.dataclass(frozen=True)
class GraspSlip:
    offset_m: tuple  # bottle frame
    rotation_deg: tuple  # rotation vector, bottle frame, about the grasp point
    trigger: Trigger
    pad_friction: float | None = None  # the full task: the pads' sliding friction from the trigger on


# ---------------------------------------------------------------------------- checking
def _bad(name: str, value, valid: str, fix: str):
    raise PourEnvError(f"{name}={value!r} is invalid: {valid}; {fix}")


def _real(v) -> bool:
    return (isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))
            and bool(np.isfinite(v)))


def _vector(name: str, v, sizes, fix: str) -> np.ndarray:
    ok = isinstance(v, (tuple, list, np.ndarray)) and len(v) in sizes and all(_real(x) for x in v)
    if not ok:
        _bad(name, v, f"it must be {' or '.join(map(str, sizes))} finite numbers", fix)
    return np.array([float(x) for x in v])


def _keys(name: str, v: dict, required, optional, example: str):
    if not isinstance(v, dict):
        _bad(name, v, "it must be a dict (or None for none)", f"pass e.g. {name}={example}")
    missing = [k for k in required if k not in v]
    unknown = sorted(set(v) - set(required) - set(optional), key=str)
    if missing or unknown:
        _bad(name, v, f"keys {sorted(required)} are required, {sorted(optional)} optional"
             + (f"; missing {missing}" if missing else "") + (f"; unknown {unknown}" if unknown else ""),
             f"pass e.g. {name}={example}")


def _trigger(name: str, v: dict, example: str) -> Trigger:
    at = v["at"]
    if at == "tilt_onset" and isinstance(at, str):
        tilt = v.get("tilt_deg", TILT_ONSET_DEG)
        if not _real(tilt) or not 0.0 < tilt < 90.0:
            _bad(f"{name}['tilt_deg']", tilt, "the tilt onset threshold must be a number of degrees in (0, 90)",
                 f"leave it out for {TILT_ONSET_DEG:g} deg")
        return Trigger(tilt_deg=float(tilt))
    if "tilt_deg" in v:
        _bad(f"{name}['tilt_deg']", v["tilt_deg"], "tilt_deg goes with at='tilt_onset' only", "drop it or use at='tilt_onset'")
    if not (isinstance(at, (int, np.integer)) and not isinstance(at, (bool, np.bool_)) and at >= 0):
        _bad(f"{name}['at']", at, "it must be a step index (an int >= 0: the perturbation starts with that step) "
             "or 'tilt_onset'", f"pass e.g. {name}={example}")
    return Trigger(step=int(at))


CUP_SHIFT_EXAMPLE = "{'offset_m': (0.05, 0.0), 'at': 'tilt_onset'}"
GRASP_SLIP_EXAMPLE = "{'offset_m': (0.0, 0.0, -0.02), 'rotation_deg': (0.0, 10.0, 0.0), 'at': 30}"


def parse_cup_shift(v) -> CupShift | None:
    """The cup_shift reset option, checked (None: no shift)."""
    if v is None or isinstance(v, CupShift):
        return v
    name, ex = "cup_shift", CUP_SHIFT_EXAMPLE
    _keys(name, v, ("offset_m", "at"), ("duration_s", "tilt_deg"), ex)
    off = _vector(f"{name}['offset_m']", v["offset_m"], (2, 3), f"pass (dx, dy) in metres, e.g. {ex}")
    if len(off) == 3 and off[2] != 0.0:
        _bad(f"{name}['offset_m']", v["offset_m"], "the cup slides on the table: its z offset must be 0",
             "pass (dx, dy)")
    if np.hypot(off[0], off[1]) > MAX_CUP_SHIFT_M:
        _bad(f"{name}['offset_m']", v["offset_m"], f"the shift must be at most {MAX_CUP_SHIFT_M} m long",
             "pass a shorter offset, e.g. (0.05, 0.0)")
    dur = v.get("duration_s", DEFAULT_CUP_SHIFT_DURATION_S)
    if not _real(dur) or not scene.TIMESTEP_S <= dur <= MAX_CUP_SHIFT_DURATION_S:
        _bad(f"{name}['duration_s']", dur, f"it must be a number of seconds in [{scene.TIMESTEP_S}, "
             f"{MAX_CUP_SHIFT_DURATION_S}]", f"leave it out for {DEFAULT_CUP_SHIFT_DURATION_S} s")
    return CupShift((float(off[0]), float(off[1]), 0.0), _trigger(name, v, ex), float(dur))


def parse_grasp_slip(v) -> GraspSlip | None:
    """The grasp_slip reset option, checked (None: no slip)."""
    if v is None or isinstance(v, GraspSlip):
        return v
    name, ex = "grasp_slip", GRASP_SLIP_EXAMPLE
    _keys(name, v, ("at",), ("offset_m", "rotation_deg", "tilt_deg", "pad_friction"), ex)
    if "pad_friction" in v:  # the full task's physical slip
        mu = v["pad_friction"]
        if "offset_m" in v or "rotation_deg" in v:
            _bad(name, v, "pad_friction (the full task's physical slip) and offset_m / rotation_deg (the lifted "
                 "protocol's scripted one) do not go together", "pass one kind, e.g. {'pad_friction': 0.02, 'at': 'tilt_onset'}")
        if not _real(mu) or not 0.0 < float(mu) <= MAX_PAD_FRICTION:
            _bad(f"{name}['pad_friction']", mu, f"a sliding friction coefficient in (0, {MAX_PAD_FRICTION:g}]",
                 "pass e.g. 0.02 (a slippery bottle)")
        return GraspSlip((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), _trigger(name, v, ex), pad_friction=float(mu))
    off = _vector(f"{name}['offset_m']", v.get("offset_m", (0.0, 0.0, 0.0)), (3,),
                  f"pass (dx, dy, dz) in metres in the bottle frame, e.g. {ex}")
    rot = _vector(f"{name}['rotation_deg']", v.get("rotation_deg", (0.0, 0.0, 0.0)), (3,),
                  f"pass a rotation vector in degrees in the bottle frame, e.g. {ex}")
    if np.linalg.norm(off) > MAX_SLIP_OFFSET_M:
        _bad(f"{name}['offset_m']", v["offset_m"], f"a slip in the hand is at most {MAX_SLIP_OFFSET_M} m long",
             "pass a shorter offset, e.g. (0.0, 0.0, -0.02)")
    if np.linalg.norm(rot) > MAX_SLIP_ROTATION_DEG:
        _bad(f"{name}['rotation_deg']", v["rotation_deg"], f"a slip in the hand turns the bottle by at most "
             f"{MAX_SLIP_ROTATION_DEG:g} deg", "pass a smaller rotation, e.g. (0.0, 10.0, 0.0)")
    return GraspSlip(tuple(map(float, off)), tuple(map(float, rot)), _trigger(name, v, ex))


def check_first_frame_noise(v, depth_noise_std: float):
    """The first_frame_noise reset option (a factor on the first observation's depth noise), checked."""
    if v is None:
        return None
    if not _real(v) or not 0.0 <= v <= MAX_FIRST_FRAME_NOISE:
        _bad("first_frame_noise", v, f"it must be a factor in [0, {MAX_FIRST_FRAME_NOISE:g}] on depth_noise_std "
             "for the first observation", "pass e.g. first_frame_noise=5.0 (or None for none)")
    if depth_noise_std * v > MAX_DEPTH_NOISE_STD_M:
        _bad("first_frame_noise", v, f"depth_noise_std {depth_noise_std} x {v} exceeds {MAX_DEPTH_NOISE_STD_M} m",
             "pass a smaller factor")
    return float(v)


def check(opts: dict) -> dict:
    """The perturbation options of opts (merged reset options), parsed: {name: spec or None}."""
    return {"cup_shift": parse_cup_shift(opts.get("cup_shift")),
            "grasp_slip": parse_grasp_slip(opts.get("grasp_slip")),
            "first_frame_noise": check_first_frame_noise(opts.get("first_frame_noise"), opts.get("depth_noise_std", 0.0))}


# ---------------------------------------------------------------------------- running
def min_jerk_rate(tau):
    """d min_jerk / d tau (tau in [0, 1])."""
    t = np.clip(tau, 0.0, 1.0)
    return 30.0 * t * t * (1.0 - t) ** 2


class EpisodePerturbations:
    """The perturbations of one episode: fires them during the physics steps and reports them."""

    def __init__(self, specs: dict, sim, driver, robot_env: bool):
        """specs: the merged reset options (their perturbation entries parsed by check())."""
        self.sim, self.driver = sim, driver
        self.cup_shift, self.grasp_slip = specs["cup_shift"], specs["grasp_slip"]
        self.first_frame_noise = specs["first_frame_noise"]
        if self.grasp_slip is not None and not robot_env:
            raise PourEnvError("grasp_slip is for the robot envs (the bottle in a robot hand); the human "
                               "demonstrator's grip does not slip; pass grasp_slip=None")
        full = getattr(driver, "free_bottle", False)  # the full task's driver: a free bottle, held by friction
        if self.grasp_slip is not None and full and self.grasp_slip.pad_friction is None:
            raise PourEnvError("grasp_slip: in the full task the bottle is free in the gripper and its slip is physical; "
                               "pass {'pad_friction': 0.02, 'at': 'tilt_onset'} (the pads' friction from then on); "
                               "offset_m / rotation_deg move the lifted protocol's fixed bottle")
        if self.grasp_slip is not None and not full and self.grasp_slip.pad_friction is not None:
            raise PourEnvError("grasp_slip['pad_friction'] is the full task's physical slip (gym_pour/Pour*Full-v0); the "
                               "lifted protocol's bottle is fixed to the hand: pass offset_m / rotation_deg")
        self.report = {k: None for k in NAMES if specs[k] is not None}
        self._shift_start_s = None

    @property
    def active(self) -> bool:
        return bool(self.report)

    def place_cup(self, cup_xy):
        """The cup's start (m, world x, y) of the episode: where a shift starts from."""
        self._cup_from = np.asarray(cup_xy, dtype=float).copy()

    def fired_first_frame(self, depth_noise_std: float) -> float:
        """The first observation's depth noise std (recorded as fired)."""
        if self.first_frame_noise is None:
            return depth_noise_std
        std = depth_noise_std * self.first_frame_noise
        self.report["first_frame_noise"] = {"step": 0, "factor": self.first_frame_noise, "depth_noise_std": std}
        return std

    def _bottle_tilt_deg(self) -> float:
        R = self.sim.data.xmat[self.sim.bottle_body].reshape(3, 3)
        return math.degrees(math.acos(max(-1.0, min(1.0, R[2, 2]))))

    def _due(self, trigger: Trigger, step: int, first_substep: bool) -> bool:
        if trigger.step is not None:
            return first_substep and step == trigger.step
        return self._bottle_tilt_deg() > trigger.tilt_deg

    def before_physics_step(self, step: int, first_substep: bool, time_s: float, hold: bool = False):
        """Fire what is due and drive the shifting cup (before the physics step at time_s;
        hold: settling at reset, nothing fires)."""
        if hold:
            if self.cup_shift is not None:
                self._drive_cup(time_s)
            return
        gs = self.grasp_slip
        if gs is not None and self.report["grasp_slip"] is None and self._due(gs.trigger, step, first_substep):
            self._slip(step, time_s)
        cs = self.cup_shift
        if cs is not None:
            if self._shift_start_s is None and self._due(cs.trigger, step, first_substep):
                self._shift_start_s = time_s
                self.report["cup_shift"] = {"step": step, "time_s": time_s, "trigger": cs.trigger.describe(),
                                            "tilt_deg": self._bottle_tilt_deg(), "offset_m": list(cs.offset_m[:2]),
                                            "duration_s": cs.duration_s, "from_xy_m": self._cup_from.tolist(),
                                            "to_xy_m": (self._cup_from + cs.offset_m[:2]).tolist(), "done": False}
            self._drive_cup(time_s)  # held at its start until the shift begins

    def _drive_cup(self, time_s: float):
        cs, sim = self.cup_shift, self.sim
        tau = 0.0 if self._shift_start_s is None else (time_s - self._shift_start_s) / cs.duration_s
        off = np.asarray(cs.offset_m[:2])
        d = sim.data
        d.qpos[sim.cup_qadr] = min_jerk(tau) * off
        d.qvel[sim.cup_vadr] = min_jerk_rate(tau) / cs.duration_s * off
        sim.T_world_cup = make_T(np.eye(3), [*(self._cup_from + d.qpos[sim.cup_qadr]), 0.0])
        if tau >= 1.0:
            self.report["cup_shift"]["done"] = True
            self.report["cup_shift"]["done_time_s"] = self.report["cup_shift"].get("done_time_s", time_s)

    def _slip(self, step: int, time_s: float):
        """The bottle slips in the hand: the hand-bottle transform changes, the grains inside
        move with the bottle (the lifted protocol); the pads turn slippery (the full task)."""
        gs, sim, drv = self.grasp_slip, self.sim, self.driver
        if gs.pad_friction is not None:
            sim.model.geom_friction[list(drv.pad_geoms), 0] = gs.pad_friction
            self.report["grasp_slip"] = {"step": step, "time_s": time_s, "trigger": gs.trigger.describe(),
                                         "tilt_deg": self._bottle_tilt_deg(), "pad_friction": gs.pad_friction}
            return
        m, d = sim.model, sim.data
        mujoco.mj_kinematics(m, d)  # body poses of the current state (they lag qpos by a step otherwise)
        c = drv.T_bottle_tcp[:3, 3]  # the grasp point, bottle frame
        rv = np.radians(gs.rotation_deg)
        Rs = rot_axis(rv, np.linalg.norm(rv)) if np.linalg.norm(rv) > 0 else np.eye(3)
        S = make_T(np.eye(3), np.asarray(gs.offset_m) + c) @ make_T(Rs) @ make_T(np.eye(3), -c)
        T_hand_bottle = make_T(quat_to_mat(m.body_quat[sim.bottle_body]), m.body_pos[sim.bottle_body])
        T_hb = T_hand_bottle @ S
        m.body_pos[sim.bottle_body] = T_hb[:3, 3]
        m.body_quat[sim.bottle_body] = mat_to_quat(T_hb[:3, :3])
        T_before = sim.T_world_bottle()
        T_after = T_before @ S
        pts = sim.grain_positions()
        inside = in_bottle_mask(pts, T_before, sim.bottle_spec)
        moved = transform_points(T_after @ inv_T(T_before), pts[inside])
        for i, p in zip(np.flatnonzero(inside), moved):
            d.qpos[sim.grain_qadr[i]:sim.grain_qadr[i] + 3] = p
        mujoco.mj_kinematics(m, d)
        self.report["grasp_slip"] = {"step": step, "time_s": time_s, "trigger": gs.trigger.describe(),
                                     "tilt_deg": self._bottle_tilt_deg(), "offset_m": list(gs.offset_m),
                                     "rotation_deg": list(gs.rotation_deg), "grains_moved": int(inside.sum()),
                                     "T_tcp_bottle": inv_T(drv.T_bottle_tcp) @ S}

    def info(self) -> dict:
        return {k: (dict(v) if v is not None else None) for k, v in self.report.items()}
