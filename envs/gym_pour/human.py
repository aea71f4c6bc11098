"""Scripted human-like demonstrator for PourHuman-v0 (the thesis' human RGB-D recordings,
section 4.2: pick up the bottle, pour into the cup, place the bottle back on the table).

The hand is a mocap body welded to the free bottle; this module only plans the bottle pose
over time. Natural variation per demonstration (all drawn from the given Generator):
pre-grasp pause, lift height, transport arc height and sideways bulge, transport speed,
tilt onset (the bottle starts tilting while still travelling), pour angle and tilt speed,
pause and wobble at full tilt, pour height and offset over the cup, incomplete return to
upright, place spot, physiological tremor and a drifting wrist yaw.

It differs on purpose from the robot oracle (oracle.py): curved Bezier arcs instead of
straight segments, tilt overlapping transport, rotation about the hand (grip point) rather
than the opening, ease-in-out tilt with wobble instead of a constant-rate tilt, and a place.

Asked for part of the bottle's content, the human watches the cup and tilts back once enough
has left the bottle (:meth:`HumanDemo.stop_pouring`, called by the env's driver): the rest of the
demonstration is planned again from the pose reached, with the parameters drawn at the start.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .control import min_jerk
from .scene import BottleSpec, CupSpec
from .transforms import tilt_after_yaw

PHASES = ("pick", "pour", "place")
# a pour stopped short (the amount asked is out): the bottle tilts back about its opening, which stays
# over the cup, in two turns: a quick one by STOP_CUT_RAD within STOP_CUT_S, which cuts the stream, and a
# slow one to STOP_TILT_RAD (near upright) within STOP_TILT_BACK_S, so that the grains left slide back down
# the bottle instead of falling its length (a full bottle turned back at once pushed grains through its
# wall: docs/gym_pour.md, "The amount asked")
STOP_CUT_RAD = np.radians(60.0)
STOP_CUT_S = 0.12
STOP_TILT_RAD = np.radians(20.0)
STOP_TILT_BACK_S = 2.5
# asked for part of the content, a person tilts into the pour slowly: 3 times the drawn 0.8-1.5 s
PART_TILT_SLOWDOWN = 3.0


# the human asked for an amount looks every 20 ms and judges the stream over the last 0.2 s (grains per
# second, as a share of the content): it tilts on while the stream is thinner than HUMAN_STEADY_FLOW_SHARE,
# holds the bottle still while it is steady, turns back along its path while it is stronger than
# HUMAN_STRONG_FLOW_SHARE, and tilts back once the grains out, plus the stream times HUMAN_ANTICIPATION_S,
# reach the amount; at the end of its planned pour it holds up to HUMAN_END_HOLD_S for the rest (chosen by
# measurement: docs/gym_pour.md, "The amount asked")
HUMAN_WATCH_EVERY_S = 0.02
HUMAN_FLOW_WINDOW_S = 0.2
HUMAN_STEADY_FLOW_SHARE = 0.3
HUMAN_STRONG_FLOW_SHARE = 1.0
HUMAN_ANTICIPATION_S = 0.15
HUMAN_END_HOLD_S = 3.0
# with an obstacle on the table (obstacles.py) the human keeps its bottle this far from it (m): it plans
# its motion as usual, and while the motion would pass closer it changes the drawn heights step by step
# (over a box: lift and arc higher, the bottle steeper before the pour; under a shelf: lower), at most HUMAN_DETOUR_STEPS times
HUMAN_OBSTACLE_MARGIN_M = 0.02
HUMAN_DETOUR_STEPS = 30


class StreamWatch:
    """The human asked for ``pour_out_grains`` of a bottle of ``n_grains``, watching the stream (the
    constants above): :meth:`look` says how its demonstration's clock goes on."""

    def __init__(self, pour_out_grains: float, n_grains: int, dt_s: float = 0.002):
        self.pour_out_grains, self.n_grains, self.dt_s = float(pour_out_grains), int(n_grains), dt_s
        self.every = max(int(round(HUMAN_WATCH_EVERY_S / dt_s)), 1)
        self.glances: list[tuple[float, int]] = []  # (time s, grains out) each look, over the flow window
        self.rate = 1.0
        self.end_held_s = 0.0

    def look(self, time_s: float, grains_out, clock_s: float, pour_end_s: float) -> float | None:
        """At episode time ``time_s`` (s), every HUMAN_WATCH_EVERY_S: ``grains_out()`` left the bottle;
        the demonstration is at ``clock_s``, its planned pour ends at ``pour_end_s``. Returns the
        clock's rate (+1 on, 0 held still, -1 back along the path) or None: tilt back now."""
        if int(round(time_s / self.dt_s)) % self.every:
            return self.rate
        out = grains_out()
        self.glances = [g for g in self.glances if g[0] >= time_s - HUMAN_FLOW_WINDOW_S - 1e-9] + [(time_s, out)]
        t0, out0 = self.glances[0]
        stream = max(out - out0, 0) / (time_s - t0) if time_s > t0 else 0.0  # grains per second
        at_end = clock_s + 2 * self.every * self.dt_s >= pour_end_s
        if out + stream * HUMAN_ANTICIPATION_S >= self.pour_out_grains or self.end_held_s >= HUMAN_END_HOLD_S:
            return None
        if stream >= HUMAN_STRONG_FLOW_SHARE * self.n_grains:
            self.rate = -1.0
        elif at_end or stream >= HUMAN_STEADY_FLOW_SHARE * self.n_grains:
            self.rate = 0.0
            self.end_held_s += self.every * self.dt_s if at_end else 0.0
        else:
            self.rate = 1.0
        return self.rate


def _ease_out(s):
    """0 -> 1, fastest at the start (a quick reaction): 1 - (1 - s)^2."""
    return 1.0 - (1.0 - s) ** 2


def bezier2(p0, p1, p2, s):
    s = np.asarray(s)[:, None]
    return (1 - s) ** 2 * p0 + 2 * (1 - s) * s * p1 + s ** 2 * p2


def smooth_noise(n: int, rng: np.random.Generator, dt: float, cutoff_hz: float, amplitude: float) -> np.ndarray:
    """(n,) low-pass Gaussian noise (moving average of white noise) scaled to `amplitude` std."""
    w = max(int(1.0 / (cutoff_hz * dt)), 1)
    x = rng.normal(size=n + w)
    y = np.convolve(x, np.ones(w) / w, mode="valid")[:n]
    return y / (y.std() + 1e-12) * amplitude


@dataclasses.dataclass
class HumanDemo:
    """A planned demonstration sampled at `dt_s`: bottle base position (T, 3) and quaternion
    wxyz (T, 4) in the world frame, phase boundaries in seconds, the sampled parameters."""

    dt_s: float
    positions_m: np.ndarray
    quats_wxyz: np.ndarray
    phase_times_s: dict  # phase -> (start_s, end_s)
    params: dict
    # what stop_pouring needs: the untremored grip path (T, 3) m, tilt and yaw (T,) rad, the tremor
    # (T, 3) m, the tilt axis, the grip height (m), the tail's planner and when the pour may stop (s)
    grip_m: np.ndarray | None = None
    tilt_rad: np.ndarray | None = None
    yaw_rad: np.ndarray | None = None
    tremor_m: np.ndarray | None = None
    tilt_axis: np.ndarray | None = None
    grip_height_m: float = 0.0
    tail: object = None  # (grip (3,), tilt, yaw) -> [(duration_s, fn)]: untilt, place, lower, release
    pour_window_s: tuple = (0.0, 0.0)  # (start, end) s of the *pour* phase as planned: transport, tilt in, hold
    lift_index: int = 0  # the first sample with tremor (the bottle leaves the table)
    stopped_at_s: float | None = None

    @property
    def duration_s(self) -> float:
        return (len(self.positions_m) - 1) * self.dt_s

    def pose_at(self, t_s: float):
        i = int(np.clip(round(t_s / self.dt_s), 0, len(self.positions_m) - 1))
        return self.positions_m[i], self.quats_wxyz[i]

    def can_stop_pouring(self, t_s: float) -> bool:
        """Whether the pour may still be cut short at ``t_s`` (s): within the planned *pour* phase
        (the transport, which already tilts, the tilt into the pour and the hold), not stopped yet."""
        a, b = self.pour_window_s
        return self.stopped_at_s is None and self.tail is not None and a <= t_s < b

    def stop_pouring(self, t_s: float) -> HumanDemo:
        """The demonstration tilting back from ``t_s`` (s) on: the pose reached at ``t_s`` is kept,
        and the untilt, the place, the lowering and the release follow from it (the same parameters,
        the same tremor). The *pour* phase ends at ``t_s``."""
        if not self.can_stop_pouring(t_s):
            raise ValueError(f"the pour cannot stop at t = {t_s:.3f} s (window {self.pour_window_s}, "
                             f"stopped at {self.stopped_at_s})")
        i = int(round(t_s / self.dt_s))
        g, tl, yw, seg_end = _sample_segments(self.tail(self.grip_m[i], self.tilt_rad[i], self.yaw_rad[i], stop=True),
                                              self.dt_s)
        grip = np.concatenate([self.grip_m[:i], g])
        tilt = np.concatenate([self.tilt_rad[:i], tl])
        yaw = np.concatenate([self.yaw_rad[:i], yw])
        n = len(grip)
        tremor = np.resize(self.tremor_m, (n, 3))  # the same tremor, repeated if the demonstration grew
        fade = np.ones(n)
        fade[:self.lift_index] = 0.0  # no tremor before the lift and once set down
        fade[i + int(seg_end[-3] / self.dt_s):] = 0.0
        base, quats = _bottle_poses(grip + fade[:, None] * tremor, tilt, yaw, self.tilt_axis, self.grip_height_m)
        phases = {"pick": self.phase_times_s["pick"], "pour": (self.phase_times_s["pour"][0], i * self.dt_s),
                  "place": (i * self.dt_s, (n - 1) * self.dt_s)}
        return dataclasses.replace(self, positions_m=base, quats_wxyz=quats, phase_times_s=phases, grip_m=grip,
                                   tilt_rad=tilt, yaw_rad=yaw, tremor_m=tremor, stopped_at_s=i * self.dt_s)

    def phase_at(self, t_s: float) -> str:
        for name in PHASES:
            a, b = self.phase_times_s[name]
            if t_s < b:
                return name
        return PHASES[-1]


def plan_human_demo(bottle_start_m, cup_pos_m, bottle: BottleSpec, cup: CupSpec, rng: np.random.Generator,
                    dt_s: float = 0.002, part: bool = False, adjust: dict | None = None) -> HumanDemo:
    """Plan one pick -> pour -> place demonstration (bottle base poses, world frame, m). ``part``:
    asked for part of the content, the human tilts into the pour PART_TILT_SLOWDOWN times slower
    (the same draws), so that the flow builds up gently and it can stop it in time. ``adjust``:
    drawn parameters replaced after the draw (:func:`plan_around_obstacle`'s detours)."""
    b0 = np.asarray(bottle_start_m, dtype=float)
    cup_c = np.asarray(cup_pos_m, dtype=float)
    hg = bottle.grasp_height_m
    up = np.array([0.0, 0.0, 1.0])
    d = cup_c[:2] - b0[:2]
    d = np.append(d / np.linalg.norm(d), 0.0)  # pour direction (horizontal unit)
    axis = np.cross(up, d)  # tilting about +axis moves the bottle top toward d
    side = np.cross(up, d)

    p = dict(
        pause_s=rng.uniform(0.2, 0.6), lift_m=rng.uniform(0.05, 0.12), lift_s=rng.uniform(0.5, 0.9),
        arc_m=rng.uniform(0.04, 0.14), bulge_m=rng.uniform(-0.05, 0.05), transport_s=rng.uniform(1.0, 1.9),
        tilt_onset=rng.uniform(0.35, 0.8), pre_tilt_rad=np.radians(rng.uniform(30, 65)),
        pour_rad=np.radians(rng.uniform(120, 150)), tilt_s=rng.uniform(0.8, 1.5),
        hold_s=rng.uniform(0.6, 1.4), wobble_rad=np.radians(rng.uniform(0.5, 3.0)), wobble_hz=rng.uniform(1.0, 2.5),
        pour_height_m=rng.uniform(0.025, 0.06), pour_offset_frac=rng.uniform(0.0, 0.35),
        end_tilt_rad=np.radians(rng.uniform(0.0, 8.0)), untilt_s=rng.uniform(0.6, 1.1),
        place_arc_m=rng.uniform(0.03, 0.09), place_s=rng.uniform(1.0, 1.7), lower_s=rng.uniform(0.4, 0.7),
        release_s=rng.uniform(0.3, 0.5), tremor_m=rng.uniform(0.0004, 0.0012),
        yaw_drift_rad=np.radians(rng.uniform(-15, 15)),
    )
    if part:
        p["tilt_s"] *= PART_TILT_SLOWDOWN
    p.update(adjust or {})
    place_offset = rng.normal(size=2) * 0.015
    place_xy = b0[:2] + np.clip(place_offset, -0.03, 0.03) - d[:2] * p.get("place_back_m", 0.0)
    p["place_xy_m"] = place_xy

    # key geometry: the opening over the cup at full tilt, slightly toward the bottle side
    rim_top = cup_c + up * cup.height_m
    open_final = rim_top + up * p["pour_height_m"] - d * p["pour_offset_frac"] * cup.inner_radius_rim_m
    open_pre = rim_top + up * (p["pour_height_m"] + 0.03) - d * (cup.inner_radius_rim_m * 0.6 + 0.01)
    top = np.array([0, 0, bottle.height_m - hg])  # opening relative to the grip point (bottle frame)

    def grip_for_opening(opening, tilt, yaw):
        return opening - tilt_after_yaw(axis, tilt, yaw).apply(top)

    # phase segments as (duration, function tau -> (grip point, tilt, yaw))
    grip0 = b0 + up * hg
    grip_lift = grip0 + up * p["lift_m"] + side * rng.uniform(-0.01, 0.01)
    yaw_end = p["yaw_drift_rad"]
    grip_pre = grip_for_opening(open_pre, p["pre_tilt_rad"], 0.6 * yaw_end)
    segs = []
    segs.append((p["pause_s"], lambda s: (np.repeat(grip0[None], len(s), 0), 0 * s, 0 * s)))

    def lift(s):
        m = min_jerk(s)
        return grip0 + m[:, None] * (grip_lift - grip0), 0 * s, 0.1 * yaw_end * m
    segs.append((p["lift_s"], lift))

    ctrl = (grip_lift + grip_pre) / 2 + up * p["arc_m"] + side * p["bulge_m"]

    def transport(s):
        m = min_jerk(s)
        pos = bezier2(grip_lift, ctrl, grip_pre, m)
        onset = p["tilt_onset"]
        tilt = p["pre_tilt_rad"] * min_jerk((s - onset) / (1 - onset))
        return pos, tilt, yaw_end * (0.1 + 0.5 * m)
    segs.append((p["transport_s"], transport))

    def tilt_in(s):
        m = min_jerk(s)
        tilt = p["pre_tilt_rad"] + (p["pour_rad"] - p["pre_tilt_rad"]) * m
        yaw = yaw_end * (0.6 + 0.4 * m)
        opening = open_pre[None] + m[:, None] * (open_final - open_pre)[None]
        pos = np.array([grip_for_opening(o, t, y) for o, t, y in zip(opening, tilt, yaw)])
        return pos, tilt, yaw
    segs.append((p["tilt_s"], tilt_in))
    grip_full = grip_for_opening(open_final, p["pour_rad"], yaw_end)

    def hold(s):
        t = s * p["hold_s"]
        wob = p["wobble_rad"] * np.sin(2 * np.pi * p["wobble_hz"] * t) * np.sin(np.pi * s)
        return np.repeat(grip_full[None], len(s), 0), p["pour_rad"] + wob, yaw_end + 0 * s
    segs.append((p["hold_s"], hold))
    # Thesis Table 4.1: *pour* ends tilted (rotation ~135 deg) and *place* starts tilted
    # (~133 deg): the untilt belongs to *place*.
    pour_end_index = len(segs)
    back_up_m = rng.uniform(0.0, 0.03)
    grip_place_hover = np.array([place_xy[0], place_xy[1], grip0[2] + 0.015])
    grip_down = np.array([place_xy[0], place_xy[1], grip0[2] + 0.0005])

    def tail(grip_from, tilt_from, yaw_from, stop: bool = False):
        """The segments after the pour, from the grip point (m), tilt and yaw (rad) reached. A pour
        stopped short (``stop``) first tilts back about the opening, which stays over the cup, to
        STOP_TILT_RAD (STOP_CUT_RAD quickly, then slowly): the grains still flowing land in the cup."""
        segs_stop = []
        if stop and tilt_from > STOP_TILT_RAD:
            opening = grip_from + tilt_after_yaw(axis, tilt_from, yaw_from).apply(top)
            cut_to = max(tilt_from - STOP_CUT_RAD, STOP_TILT_RAD)
            for dur, a, b, ease in ((STOP_CUT_S, tilt_from, cut_to, _ease_out), (STOP_TILT_BACK_S, cut_to, STOP_TILT_RAD, min_jerk)):
                def tilt_back(s, a=a, b=b, ease=ease):
                    tilt = a + (b - a) * ease(s)
                    return np.array([grip_for_opening(opening, t, yaw_from) for t in tilt]), tilt, yaw_from + 0 * s
                segs_stop.append((dur, tilt_back))
            grip_from, tilt_from = grip_for_opening(opening, STOP_TILT_RAD, yaw_from), STOP_TILT_RAD
        grip_back = grip_from - d * 0.04 + up * (back_up_m - p.get("untilt_drop_m", 0.0))

        def untilt(s):
            m = min_jerk(s)
            pos = grip_from + m[:, None] * (grip_back - grip_from)
            tilt = tilt_from + (p["end_tilt_rad"] - tilt_from) * m
            return pos, tilt, yaw_from * (1 - 0.3 * m)
        ctrl2 = (grip_back + grip_place_hover) / 2 + up * p["place_arc_m"]

        def place(s):
            m = min_jerk(s)
            tilt = p["end_tilt_rad"] * (1 - m)
            return bezier2(grip_back, ctrl2, grip_place_hover, m), tilt, yaw_end * 0.7 * (1 - m)

        def lower(s):
            m = min_jerk(s)
            return grip_place_hover + m[:, None] * (grip_down - grip_place_hover), 0 * s, 0 * s
        return segs_stop + [(p["untilt_s"], untilt), (p["place_s"], place), (p["lower_s"], lower),
                (p["release_s"], lambda s: (np.repeat(grip_down[None], len(s), 0), 0 * s, 0 * s))]
    segs += tail(grip_full, p["pour_rad"], yaw_end)

    grip, tilt, yaw, seg_end_t = _sample_segments(segs, dt_s)
    n = len(grip)
    # tremor, fading out where the bottle touches the table
    fade = np.ones(n)
    i_lift = int(seg_end_t[0] / dt_s)
    i_down = int(seg_end_t[-3] / dt_s)
    fade[:i_lift] = 0.0
    fade[i_down:] = 0.0
    tremor = np.stack([smooth_noise(n, rng, dt_s, 3.0, p["tremor_m"]) for _ in range(3)], axis=1)
    base, quats = _bottle_poses(grip + fade[:, None] * tremor, tilt, yaw, axis, hg)
    phase_times = {"pick": (0.0, seg_end_t[1]), "pour": (seg_end_t[1], seg_end_t[pour_end_index - 1]),
                   "place": (seg_end_t[pour_end_index - 1], (n - 1) * dt_s)}
    return HumanDemo(dt_s, base, quats, phase_times, p, grip_m=grip, tilt_rad=tilt, yaw_rad=yaw, tremor_m=tremor,
                     tilt_axis=axis, grip_height_m=hg, tail=tail, pour_window_s=phase_times["pour"], lift_index=i_lift)


def _sample_segments(segs, dt_s: float):
    """Sample (duration_s, fn) segments densely at ``dt_s``: grip (K, 3) m, tilt, yaw (K,) rad and
    each segment's end time (s); the last segment's end pose is the last sample."""
    pos_l, tilt_l, yaw_l, seg_end_t = [], [], [], []
    t_acc = 0.0
    for dur, fn in segs:
        n = max(int(round(dur / dt_s)), 1)
        s = np.arange(n) / n
        g, tl, yw = fn(s)
        pos_l.append(np.asarray(g)), tilt_l.append(np.asarray(tl)), yaw_l.append(np.asarray(yw))
        t_acc += n * dt_s
        seg_end_t.append(t_acc)
    g, tl, yw = segs[-1][1](np.array([1.0]))
    pos_l.append(g), tilt_l.append(tl), yaw_l.append(yw)
    return np.concatenate(pos_l), np.concatenate(tilt_l), np.concatenate(yaw_l), seg_end_t


def _bottle_poses(grip, tilt, yaw, axis, grip_height_m: float):
    """Bottle base positions (K, 3) m and quaternions wxyz (K, 4) from the grip point's path."""
    R = tilt_after_yaw(axis, tilt, yaw)
    base = grip - R.apply(np.array([0.0, 0.0, grip_height_m]))
    quats = R.as_quat(scalar_first=True)
    quats[quats[:, 0] < 0] *= -1
    return base, quats



def _detour(kind: str, p: dict) -> dict:
    """One step of the human's detour round an obstacle of ``kind``: the drawn heights changed (m)."""
    if kind == "box":  # over it
        return {"lift_m": p["lift_m"] + 0.01, "arc_m": p["arc_m"] + 0.01, "pour_height_m": p["pour_height_m"] + 0.004,
                "place_arc_m": p["place_arc_m"] + 0.01, "pre_tilt_rad": min(np.radians(95.0), p["pre_tilt_rad"] + 0.06),
                "place_back_m": p.get("place_back_m", 0.0) + 0.005}  # put back a little farther from it
    if kind == "shelf":  # under it
        return {"lift_m": max(0.03, 0.9 * p["lift_m"]), "arc_m": 0.8 * p["arc_m"], "place_arc_m": 0.8 * p["place_arc_m"],
                "pour_height_m": max(0.015, 0.9 * p["pour_height_m"]), "pour_rad": max(np.radians(115.0), p["pour_rad"] - 0.05),
                "untilt_drop_m": p.get("untilt_drop_m", 0.0) + 0.01}  # the bottle lowered while it untilts
    return {"bulge_m": p["bulge_m"] + 0.01}  # past it


def obstacle_clearance(demo: HumanDemo, obstacle, bottle: BottleSpec, every: int = 15) -> float:
    """The closest the demonstration's bottle comes to the obstacle (m; negative: into it), over every
    ``every``-th sample of its motion (obstacles.signed_distance of the bottle's surface points)."""
    from .obstacles import bottle_surface_points, signed_distance
    from .transforms import quat_to_mat

    surface = bottle_surface_points(bottle)
    idx = np.arange(0, len(demo.positions_m), every)
    R = np.stack([quat_to_mat(q) for q in demo.quats_wxyz[idx]])
    points = np.einsum("kij,pj->kpi", R, surface) + demo.positions_m[idx, None, :]
    return float(signed_distance(obstacle, points).min())


def plan_around_obstacle(obstacle, bottle_start_m, cup_pos_m, bottle: BottleSpec, cup: CupSpec,
                         rng: np.random.Generator, dt_s: float = 0.002, part: bool = False) -> HumanDemo:
    """:func:`plan_human_demo` kept HUMAN_OBSTACLE_MARGIN_M clear of ``obstacle`` (obstacles.ObstaclePose):
    the same draws, then the drawn heights changed step by step (:func:`_detour`) until the motion is
    clear. ``params`` records the clearance (m) and the steps taken."""
    from .errors import PourEnvError

    start = rng.bit_generator.state
    adjust: dict = {}
    for step in range(HUMAN_DETOUR_STEPS + 1):
        rng.bit_generator.state = start
        demo = plan_human_demo(bottle_start_m, cup_pos_m, bottle, cup, rng, dt_s=dt_s, part=part, adjust=adjust)
        clearance = obstacle_clearance(demo, obstacle, bottle)
        if clearance >= HUMAN_OBSTACLE_MARGIN_M:
            demo.params.update(obstacle_clearance_m=clearance, detour_steps=step)
            return demo
        adjust = {**adjust, **_detour(obstacle.kind, demo.params)}
    raise PourEnvError(f"the human demonstrator found no motion {HUMAN_OBSTACLE_MARGIN_M} m clear of the {obstacle.kind} "
                       f"in {HUMAN_DETOUR_STEPS} detour steps (closest {clearance:.3f} m); place the objects farther apart")
