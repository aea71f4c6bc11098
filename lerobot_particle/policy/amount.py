"""The amount asked: the closed loop watches the cup fill and ends the pour (beyond the thesis, its 6.2).

A person asked for "half the bottle" watches the cup and turns the bottle back in time. With
``replan_hz`` > 0 and an observation that states the request (``observation.pour_request``) and
carries the depth frames of a camera that looks into the cup (``observation.cup_depth``, its
calibration ``observation.cup_depth_camera``; gym_pour's ``cup_depth=True``), the policy does the
same, per scene (:class:`CupWatch`):

1. From the first frame: the cup's floor (:func:`~lerobot_particle.geometry.cup_floor`).
2. Every observation tick: the grains in the cup (:func:`~lerobot_particle.geometry.fill_volume`,
   read off the measured calibration, :data:`AmountLoopConfig.amount_calibration_grains`) and how
   fast they come.
3. While the stream is steady (at least ``amount_steady_flow_share`` of the content per second),
   the plan holds its tilt; once the grains seen, plus what the stream brings within
   ``amount_anticipation_s``, plus what still comes once a stream has flowed and the bottle turns
   back (``amount_after_stop_remaining_share`` of what is still in the bottle, plus
   ``amount_after_stop_share`` of the content: the grains in the neck and sliding), reach the
   request, the pour ends: the servo turns the bottle back about its opening
   (:meth:`~lerobot_particle.planning.closed_loop.PlanServo.end_pour`).

A request for all of the content (share 1, and every observation without a request) is the
thesis' pour: nothing changes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import geometry as g
from ..data.prepared import REQUEST_KEY  # the request, as the datasets carry it (re-exported here)
from .errors import ParticlePolicyError
from .statistics import as_numpy

#: observation keys (gym_pour: "cup_depth", "cup_depth_camera"; "pour_request" is REQUEST_KEY)
DEPTH_KEY = "observation.cup_depth"
CAMERA_KEY = "observation.cup_depth_camera"
#: the fill levels and shares the policy may be asked for (gym_pour's demonstrations cover them)
FILL_RANGE = (0.2, 1.0)
SHARE_RANGE = (0.1, 1.0)
#: amount_finish_s never asks for a stream below this share of the content per second
FINISH_MIN_FLOW_SHARE = 0.05
#: what the quick turn back at the end of a pour turns about (AmountLoopConfig.amount_cut_about)
CUT_PIVOTS = ("opening", "hand", "hand_past_horizontal")


@dataclass
class AmountLoopConfig:
    """The closed loop on the amount (module docstring); the policy config inherits these fields.

    amount_calibration_grain_volumes / amount_calibration_grains: the grains under the surface the
        camera sees, read off a measured line through (0, 0) and these knots (x = volume / one grain's
        volume, and the grains n there: :func:`~lerobot_particle.geometry.grains_from_calibration`;
        measured on gym_pour's human pours: ``benchmarks/bench_cup_content.py``).
    amount_packing / amount_packing_slope: the older form, used where the calibration is empty (a
        checkpoint saved with it keeps it only if it also says ``amount_calibration_grain_volumes=[]``):
        n = x (φ − k x) (:func:`~lerobot_particle.geometry.grains_from_volume`).
    amount_grain_radius_m: the grains' radius (m); gym_pour's chickpeas: 5 mm.
    amount_anticipation_s: the pour ends when the grains seen plus the stream times this reach
        the request (the grains in flight and in the neck still come while the bottle turns back).
    amount_after_stop_remaining_share / amount_after_stop_share: and, once a steady stream has been
        seen, plus the first share of what is still in the bottle (the content less the grains seen)
        and the second of the content: the grains that reach the cup after the watch decides (those
        landed and not yet seen, in flight, and leaving the bottle while it turns back), which grow
        with what the bottle still holds, not with the stream seen (measured on four configurations
        outside the benchmark: docs/policy.md, "The amount asked").
    amount_steady_flow_share: the plan holds its tilt while the stream is at least this share of
        the content per second (and until it thins to a third of that); above
        ``amount_strong_flow_share`` it goes back along the plan (the tilt eases) until it is not.
    amount_finish_s: near the request the stream may bring at most what remains within this long (s; 0:
        off): the plan holds its tilt above remaining / amount_finish_s per second and eases it above twice
        that (or above the content-based rates, whichever is lower). A person slows the pour as the cup
        nears the amount: a slow stream at the stop leaves little to come after it.
    amount_slow_above_deg / amount_slow_pace: beyond this tilt the plan advances one frame every
        ``amount_slow_pace`` control steps: near the tilt at which the grains start to flow, a
        person asked for part of the content tilts slowly.
    amount_flow_window_s: the stream is judged over this long (s).
    amount_cut_deg / amount_cut_s: the first, quick turn back about the opening (quicker, and the
        arm falls behind it: gym_pour flags the Franka's tracking at 60 deg in 0.3 s).
    amount_cut_about: what the quick turn back turns about: "opening" (the bottle's opening: it stays
        over the cup) or "hand" (the point of the bottle's axis level with the hand: the wrist turns,
        the hand stays, the opening rises out of the stream; the arm need not reach down and out) or
        "hand_past_horizontal" (the hand where the bottle is tilted past horizontal, the opening below:
        turned about the hand at a lower tilt, the opening swings back off the cup).
    amount_cut_keeps_height: the quick turn back lifts the bottle so that neither its opening nor its
        base goes below where it was at the stop (:meth:`~lerobot_particle.planning.closed_loop.PlanServo.
        end_pour`, ``keep_height``): turned about the opening near or past horizontal, the bottle's body
        swings down onto the cup's rim and the arm, held there, falls behind (gym_pour: ``tracking``).
    amount_back_deg / amount_back_s: then a slow one about the base, to this tilt from upright.

    The defaults were chosen on four configurations outside the benchmark's closed loop, every fill
    (docs/policy.md, "The amount asked"), not on the benchmark.
    """

    amount_calibration_grain_volumes: tuple[float, ...] = (40.0, 80.0, 120.0, 160.0, 200.0, 280.0)
    amount_calibration_grains: tuple[float, ...] = (27.6, 54.2, 90.9, 117.2, 143.3, 187.7)
    amount_packing: float = 0.513
    amount_packing_slope: float = -1.44e-3
    amount_grain_radius_m: float = 0.005
    amount_anticipation_s: float = 0.0
    amount_after_stop_remaining_share: float = 0.1
    amount_after_stop_share: float = 0.0
    amount_steady_flow_share: float = 0.3
    amount_strong_flow_share: float = 1.0
    amount_finish_s: float = 1.0
    amount_slow_above_deg: float = 30.0
    amount_slow_pace: int = 5
    amount_flow_window_s: float = 0.3
    amount_cut_deg: float = 40.0
    amount_cut_s: float = 0.4
    amount_cut_about: str = "opening"
    amount_cut_keeps_height: bool = True
    amount_back_deg: float = 20.0
    amount_back_s: float = 2.0

    def check_amount_loop(self) -> None:
        """Typed errors for amount settings that cannot work."""
        if not (isinstance(self.amount_packing_slope, int | float) and math.isfinite(self.amount_packing_slope)):
            raise ParticlePolicyError(f"amount_packing_slope: expected a finite number, got {self.amount_packing_slope!r}")
        for name in ("amount_packing", "amount_grain_radius_m", "amount_flow_window_s", "amount_cut_s", "amount_back_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ParticlePolicyError(f"{name}: expected a positive number, got {v!r}")
        for name in ("amount_anticipation_s", "amount_after_stop_share", "amount_steady_flow_share", "amount_strong_flow_share",
                     "amount_finish_s", "amount_slow_above_deg"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ParticlePolicyError(f"{name}: expected a number >= 0, got {v!r}")
        if not (isinstance(self.amount_slow_pace, int) and self.amount_slow_pace >= 1):
            raise ParticlePolicyError(f"amount_slow_pace: expected a whole number of control steps >= 1, got "
                                      f"{self.amount_slow_pace!r}")
        if self.amount_calibration_grain_volumes or self.amount_calibration_grains:
            try:
                g.grains_from_calibration(0.0, 0.005, self.amount_calibration_grain_volumes, self.amount_calibration_grains)
            except (g.GeometryError, TypeError, ValueError) as e:
                raise ParticlePolicyError(f"amount_calibration_grain_volumes / amount_calibration_grains: {e}") from e
        if not isinstance(self.amount_cut_keeps_height, bool):
            raise ParticlePolicyError(f"amount_cut_keeps_height: expected true or false, got {self.amount_cut_keeps_height!r}")
        if self.amount_cut_about not in CUT_PIVOTS:
            raise ParticlePolicyError(f"amount_cut_about: expected one of {CUT_PIVOTS}, got {self.amount_cut_about!r}")
        if not (isinstance(self.amount_after_stop_remaining_share, int | float)
                and 0 <= self.amount_after_stop_remaining_share < 1):
            raise ParticlePolicyError(f"amount_after_stop_remaining_share: expected a share in [0, 1) of what is still in the "
                                      f"bottle, got {self.amount_after_stop_remaining_share!r}")
        if not 0 < self.amount_cut_deg <= 180 or not 0 <= self.amount_back_deg < 90:
            raise ParticlePolicyError(f"amount_cut_deg: expected (0, 180], amount_back_deg [0, 90); got "
                                      f"{self.amount_cut_deg!r}, {self.amount_back_deg!r}")


@dataclass(frozen=True)
class PourRequest:
    """What the user asks of one scene: the bottle's fill level (share of its capacity), the share
    of its content to pour, and the content in grains (the user states it: a bottle is opaque)."""

    fill: float
    share: float
    content_grains: float

    @property
    def grains(self) -> float:
        return self.share * self.content_grains


def pour_requests(batch, batch_size: int) -> list[PourRequest] | None:
    """The requests (B,) of ``observation.pour_request`` ((B, 3): fill, share, content grains),
    None when the batch has none. A value outside what the policy was made for is a typed error,
    not an extrapolation."""
    if REQUEST_KEY not in batch:
        return None
    raw = as_numpy(batch[REQUEST_KEY])
    if raw.size != 3 * batch_size:
        raise ParticlePolicyError(f"{REQUEST_KEY}: expected ({batch_size}, 3) = fill level, share to pour, grains in the "
                                  f"bottle; got shape {tuple(raw.shape)}")
    out = []
    for fill, share, content in raw.reshape(-1, 3).astype(float):
        if not (math.isfinite(fill) and FILL_RANGE[0] - 1e-6 <= fill <= FILL_RANGE[1] + 1e-6):
            raise ParticlePolicyError(f"{REQUEST_KEY}: fill level {fill:.3g} is outside {FILL_RANGE[0]:g}..{FILL_RANGE[1]:g} "
                                      f"(a share of the bottle's capacity), the range the policy was made for")
        if not (math.isfinite(share) and SHARE_RANGE[0] - 1e-6 <= share <= SHARE_RANGE[1] + 1e-6):
            raise ParticlePolicyError(f"{REQUEST_KEY}: the share to pour {share:.3g} is outside "
                                      f"{SHARE_RANGE[0]:g}..{SHARE_RANGE[1]:g} (1 = all of the content)")
        if not (math.isfinite(content) and content >= 1):
            raise ParticlePolicyError(f"{REQUEST_KEY}: the bottle's content {content!r} grains; expected at least 1")
        out.append(PourRequest(float(fill), float(share), float(content)))
    return out


def grains_under(volume_m3: float, config: AmountLoopConfig) -> float:
    """The grains under a seen surface that encloses ``volume_m3`` (m³): the config's calibration, or
    its packing form where the calibration is empty."""
    if config.amount_calibration_grain_volumes:
        return g.grains_from_calibration(volume_m3, config.amount_grain_radius_m, config.amount_calibration_grain_volumes,
                                         config.amount_calibration_grains)
    return g.grains_from_volume(volume_m3, config.amount_grain_radius_m, config.amount_packing, config.amount_packing_slope)


def depth_points(depth_m: np.ndarray, camera: np.ndarray) -> np.ndarray:
    """World points (H*W, 3), metres, one per pixel (NaN where the depth is 0: no reading) of a
    depth frame (H, W) and its camera ((25,): K row-major, then T_world_cam)."""
    from ..data.camera import CameraModel, lift_uvd

    d = np.asarray(depth_m, dtype=np.float64)
    cam = np.asarray(camera, dtype=np.float64).reshape(-1)
    if d.ndim != 2 or cam.shape != (25,):
        raise ParticlePolicyError(f"{DEPTH_KEY} / {CAMERA_KEY}: expected a depth frame (H, W) and (25,) = K (3x3) then "
                                  f"T_world_cam (4x4); got {d.shape} and {cam.shape}")
    model = CameraModel(K=cam[:9].reshape(3, 3), dist=[], T_world_cam=cam[9:].reshape(4, 4), width=d.shape[1],
                        height=d.shape[0])
    v, u = np.mgrid[0:d.shape[0], 0:d.shape[1]]
    return lift_uvd(np.stack([u, v, d], axis=-1).reshape(-1, 3), model)


class CupWatch:
    """One scene's watch on the cup (module docstring): ``observe`` a depth frame every tick and
    read ``verdict``: "pour" (go on), "hold" (keep the tilt: the stream is steady), "back" (ease the
    tilt: the stream is strong) or "stop"."""

    def __init__(self, request: PourRequest, cup_cloud0, depth_points0, config: AmountLoopConfig):
        self.request = request
        self.config = config
        self.floor = g.cup_floor(cup_cloud0, depth_points0)
        self.history: list[tuple[float, float]] = []  # (time s, grains in the cup)
        self.verdict = "pour"
        self.stream_seen = False  # a steady stream has flowed: grains will come after the stop

    @property
    def grains(self) -> float:
        """The last estimate of the grains in the cup (NaN before one could be made)."""
        return self.history[-1][1] if self.history else float("nan")

    def observe(self, depth_points, time_s: float) -> str:
        cfg = self.config
        if self.verdict == "stop":
            return self.verdict
        volume, _ = g.fill_volume(depth_points, self.floor)
        if not math.isfinite(volume):  # the cup is hidden: keep the last verdict
            return self.verdict
        n = grains_under(volume, cfg)
        self.history.append((float(time_s), n))
        before = [(t, x) for t, x in self.history if t <= time_s - cfg.amount_flow_window_s + 1e-9]
        t0, n0 = before[-1] if before else self.history[0]  # the stream over the last window (or since the first look)
        rate = max(n - n0, 0.0) / (time_s - t0) if time_s > t0 else 0.0  # grains per second
        content = self.request.content_grains
        self.stream_seen = self.stream_seen or rate >= cfg.amount_steady_flow_share * content
        after_stop = (cfg.amount_after_stop_remaining_share * max(content - n, 0.0) + cfg.amount_after_stop_share * content
                      if self.stream_seen else 0.0)
        steady, strong = cfg.amount_steady_flow_share * content, cfg.amount_strong_flow_share * content  # grains/s
        if cfg.amount_finish_s > 0:  # near the request, what remains within amount_finish_s at most
            remaining = max(self.request.grains - n - after_stop, 0.0)
            floor = FINISH_MIN_FLOW_SHARE * content  # below it the count's own noise would hold the tilt
            steady = min(steady, max(remaining / cfg.amount_finish_s, floor))
            strong = min(strong, max(2.0 * remaining / cfg.amount_finish_s, 2.0 * floor))
        if n + rate * cfg.amount_anticipation_s + after_stop >= self.request.grains:
            self.verdict = "stop"
        elif rate >= strong:
            self.verdict = "back"
        elif rate >= steady * (0.3 if self.verdict == "hold" else 1.0):
            self.verdict = "hold"  # and it holds on until the stream has thinned to a third of that
        else:
            self.verdict = "pour"
        return self.verdict
