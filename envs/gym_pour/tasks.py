"""The registered tasks (ids, agents, episode lengths) and the reset options of a PourEnv."""

from __future__ import annotations

import dataclasses

import numpy as np
from gymnasium.envs.registration import register

from . import perturbations, scene
from .errors import PourEnvError
from .obstacles import check_obstacle
from .perturbations import MAX_DEPTH_NOISE_STD_M
from .placement import PLACEMENTS

TASK_DESCRIPTION = "Pour the grains from the bottle into the cup."
# robot envs: 15 s at 10 Hz, the oracle pour (8.7 s, up to 10.4 s with an OracleVariation)
# and time for the grains to settle
DEFAULT_EPISODE_STEPS = 150
# 12 s at 10 Hz: longer than any demonstration the planner draws (at most 10.3 s); the human
# env terminates when its demonstration ends
HUMAN_EPISODE_STEPS = 120


# the full task (Pour*Full-v0): reach, grasp and close (about 4 s), the particle policy's pick, pour and place
# (each planned stage at least T = 100 steps: 30 s or more), set down, release, retreat (about 4 s)
FULL_EPISODE_STEPS = 420
#: "full": grasp the bottle from the table, pour, put it back (Pour*Full-v0); "lifted": the bottle starts
#: in the hand (the thesis' protocol, 5.2; Pour*-v0)
PROTOCOLS = ("full", "lifted")


@dataclasses.dataclass(frozen=True)
class Task:
    """A registered env: `name` (e.g. "PourFranka-v0"), `robot` (None: the human
    demonstrator) and its TimeLimit in steps."""

    name: str
    robot: str | None
    max_episode_steps: int
    protocol: str = "lifted"

    @property
    def env_id(self) -> str:
        return f"gym_pour/{self.name}"


TASKS = (Task("PourFranka-v0", "franka", DEFAULT_EPISODE_STEPS),
         Task("PourKinova-v0", "kinova", DEFAULT_EPISODE_STEPS),
         Task("PourUR5e-v0", "ur5e", DEFAULT_EPISODE_STEPS),
         Task("PourFrankaFull-v0", "franka", FULL_EPISODE_STEPS, "full"),
         Task("PourKinovaFull-v0", "kinova", FULL_EPISODE_STEPS, "full"),
         Task("PourUR5eFull-v0", "ur5e", FULL_EPISODE_STEPS, "full"),
         Task("PourHuman-v0", None, HUMAN_EPISODE_STEPS))
ENV_IDS = tuple(t.env_id for t in TASKS)


def task_for(robot, protocol: str = "lifted") -> Task:
    """The task of an agent: None (human), "franka", "kinova" or "ur5e", and a protocol (PROTOCOLS)."""
    for t in TASKS:
        if t.robot == robot and (robot is None or t.protocol == protocol):
            return t
    valid = ", ".join(repr(t.robot) for t in TASKS if t.robot)
    raise PourEnvError(f"unknown robot {robot!r}; valid: None (human), {valid}")


def register_tasks():
    """Register the TASKS with gymnasium (entry point gym_pour.env:PourEnv)."""
    for t in TASKS:
        kwargs = {"robot": t.robot} if t.protocol == "lifted" else {"robot": t.robot, "protocol": t.protocol}
        register(id=t.env_id, entry_point="gym_pour.env:PourEnv", max_episode_steps=t.max_episode_steps,
                 kwargs=kwargs)


# ---------------------------------------------------------------------------- checking values
# Every constructor argument and reset option is checked before anything is built; a bad value
# raises PourEnvError naming the argument, the value, the valid range and how to fix it.

def _bad(name: str, value, valid: str, fix: str):
    raise PourEnvError(f"{name}={value!r} ({type(value).__name__}) is invalid: {valid}; {fix}")


def is_int(v) -> bool:
    """An int or numpy integer, not a bool (isinstance(True, int) holds)."""
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def is_real(v) -> bool:
    """A finite int or float (numpy too), not a bool."""
    return (isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))
            and bool(np.isfinite(v)))


def check_int(name: str, v, lo: int, hi: int | None, fix: str, why: str = "") -> int:
    if not is_int(v) or v < lo or (hi is not None and v > hi):
        rng = f"{lo}..{hi}" if hi is not None else f">= {lo}"
        _bad(name, v, f"it must be an int {rng}{why}", fix)
    return int(v)


def check_real(name: str, v, lo: float, hi: float, fix: str, why: str = "", hi_open: bool = False) -> float:
    if not is_real(v) or v < lo or v > hi or (hi_open and v == hi):
        _bad(name, v, f"it must be a number in [{lo}, {hi}{')' if hi_open else ']'}{why}", fix)
    return float(v)


def check_bool(name: str, v) -> bool:
    if not isinstance(v, (bool, np.bool_)):
        _bad(name, v, "it must be True or False", f"pass {name}=True or {name}=False")
    return bool(v)


def check_name(name: str, v, valid, what: str) -> str:
    if not isinstance(v, str) or v not in valid:
        raise PourEnvError(f"{name}={v!r} ({type(v).__name__}): unknown {what} {v!r}; valid: {sorted(valid)}; "
                           f"pass one of these names, e.g. {name}={sorted(valid)[0]!r}")
    return v


# images: at least 8 px a side (below that the cup and bottle cover a pixel or none; record-robot-demos
# accepts 8..480), at most 2048 (memory: a 2048 x 2048 RGB-D-segmentation observation is ~60 MB)
MIN_IMAGE_PX, MAX_IMAGE_PX = 8, 2048
# points per perceived cloud: sampled with replacement, so any count works; the cap bounds an
# observation's size (100 000 points = 1.2 MB per object)
MAX_PARTICLES = 100_000
# control rate: a whole number of 2 ms physics steps per action, at least 2 (the fault monitor
# checks every second physics step) and at most 500 (1 Hz)
MIN_SUBSTEPS, MAX_SUBSTEPS = 2, 500


def check_size(name: str, v) -> tuple:
    """(H, W) ints in MIN_IMAGE_PX..MAX_IMAGE_PX."""
    ok = (isinstance(v, (tuple, list, np.ndarray)) and len(v) == 2 and all(is_int(x) for x in v)
          and all(MIN_IMAGE_PX <= x <= MAX_IMAGE_PX for x in v))
    if not ok:
        _bad(name, v, f"it must be (height, width) in pixels, two ints in {MIN_IMAGE_PX}..{MAX_IMAGE_PX}",
             f"pass e.g. {name}=(120, 160)")
    return int(v[0]), int(v[1])


def check_control_hz(v, timestep_s: float) -> int:
    """The number of physics steps per action for control_hz = v (Hz)."""
    ok = is_real(v) and v > 0
    n = 1.0 / (v * timestep_s) if ok else 0.0
    if not ok or abs(n - round(n)) > 1e-9 * n or not MIN_SUBSTEPS <= round(n) <= MAX_SUBSTEPS:
        hz = 1.0 / timestep_s
        examples = [int(hz / k) for k in range(MIN_SUBSTEPS, MAX_SUBSTEPS + 1) if hz % k == 0]
        _bad("control_hz", v, f"the control period must be a whole number k = {MIN_SUBSTEPS}..{MAX_SUBSTEPS} of "
             f"{timestep_s * 1e3:g} ms physics steps: control_hz = {hz:g} / k Hz, e.g. {examples}",
             "pass e.g. control_hz=10 (the default)")
    return int(round(n))


def check_obs_every(v) -> int:
    return check_int("obs_every", v, 0, None, "pass obs_every=1 (an observation every step) or 0 (only at reset)")


def check_n_particles(v) -> int:
    return check_int("n_particles", v, 1, MAX_PARTICLES, "pass e.g. n_particles=64 (the default)")


def check_camera_names(name: str, v, valid=None) -> tuple:
    """A tuple or list of camera names (for extra_cameras also perception.Camera objects)."""
    if isinstance(v, str) or not isinstance(v, (tuple, list)):
        _bad(name, v, "it must be a tuple of camera names", f"pass e.g. {name}=('side',), not a bare string")
    names = [c if isinstance(c, str) else getattr(c, "name", None) for c in v]
    if len(set(names)) != len(names):
        _bad(name, v, "camera names must be unique", "name each camera once")
    if valid is not None:
        unknown = [c for c in v if c not in valid]
        if unknown:
            _bad(name, v, f"unknown camera(s) {unknown}; valid: {sorted(valid)}",
                 "name the observation camera 'front', a camera of extra_cameras or one of cameras.EXTRA_CAMERAS")
    return tuple(v)


# ---------------------------------------------------------------------------- reset options
# above any pour height: the cup rims are at most 11.5 cm high, the human demos lift 5-12 cm
MAX_START_LIFT_M = 0.3
# the closest bottle/cup grid points are 20 cm apart; jittering both by up to 3 cm per axis
# keeps them 20 - 2 * sqrt(2) * 3 = 11.5 cm apart, more than the widest bottle and cup radii
# together (3.6 + 5.6 cm): the objects never overlap. Up to half the grid spacing (10 cm)
# places them anywhere between the grid points (off the grid); a draw that brings the centres
# closer than MIN_OBJECT_SEPARATION_M is drawn again (never the case up to 3 cm, so on-grid
# episodes draw exactly what they always drew).
MAX_POSITION_JITTER_M = 0.10
MIN_OBJECT_SEPARATION_M = 0.115


# the fill level: the share of the bottle's grain capacity (scene.grain_capacity) it starts with. A
# fifth is the emptiest the demonstrations cover (a near-empty bottle pours its few grains as one avalanche)
MIN_FILL, MAX_FILL = 0.2, 1.0
# the amount asked: the share of the bottle's content to pour; 1 is all of it (the thesis' pour)
MIN_POUR_AMOUNT, MAX_POUR_AMOUNT = 0.1, 1.0


def grains_for_fill(fill: float, bottle: str) -> int:
    """The number of grains of a bottle filled to ``fill`` of its capacity (at least 1)."""
    return max(1, int(round(fill * scene.grain_capacity(scene.bottle_spec(bottle)))))


def fill_of(n_grains: int, bottle: str) -> float:
    """The fill level (share of the capacity) of a bottle holding ``n_grains``."""
    return n_grains / scene.grain_capacity(scene.bottle_spec(bottle))


def check_n_grains(v, bottle: str) -> int:
    cap = scene.grain_capacity(scene.bottle_spec(bottle))
    caps = ", ".join(f"{b!r} {scene.grain_capacity(spec)}" for b, spec in scene.BOTTLE_VARIANTS.items())
    return check_int("n_grains", v, 1, cap, f"pass an int such as n_grains={scene.DEFAULT_N_GRAINS} (the default)",
                     f" (what fits the {bottle!r} bottle; capacities: {caps})")


def check_options(o: dict):
    """Raise PourEnvError naming the first invalid reset option of o (the keys present)."""
    if "cup" in o:
        check_name("cup", o["cup"], scene.CUP_VARIANTS, "cup variant")
    if "bottle" in o:
        check_name("bottle", o["bottle"], scene.BOTTLE_VARIANTS, "bottle variant")
    if "configuration" in o and o.get("placement", "grid") == "grid":  # a table placement has none (placement.py)
        scene.get_configuration(o["configuration"])
    if "appearance" in o:
        check_name("appearance", o["appearance"], scene.APPEARANCES, "appearance")
    if "obstacle" in o:
        check_obstacle(o["obstacle"])
    if "placement" in o and (not isinstance(o["placement"], str) or o["placement"] not in PLACEMENTS):
        _bad("placement", o["placement"], f"expected one of {list(PLACEMENTS)}",
             "pass placement='grid' (the default), 'table' (anywhere on the table but the held-out corner) "
             "or 'table_held_out' (the cup in that corner)")
    if "n_grains" in o:
        check_n_grains(o["n_grains"], o.get("bottle", "original"))
    if o.get("fill") is not None:
        check_real("fill", o["fill"], MIN_FILL, MAX_FILL, "pass e.g. fill=0.5 (half the bottle's grain capacity), "
                   "or fill=None to give n_grains instead", " (the share of the bottle's grain capacity)")
    if "pour_amount" in o:
        check_real("pour_amount", o["pour_amount"], MIN_POUR_AMOUNT, MAX_POUR_AMOUNT,
                   "pass e.g. pour_amount=0.5 (half of what the bottle holds) or 1 (all of it, the default)",
                   " (the share of the bottle's content to pour)")
    if "depth_noise_std" in o:
        check_real("depth_noise_std", o["depth_noise_std"], 0.0, MAX_DEPTH_NOISE_STD_M,
                   "pass e.g. depth_noise_std=0.002 (the default) or 0 for none", " m (std at 1 m depth)")
    if "depth_dropout" in o:
        check_real("depth_dropout", o["depth_dropout"], 0.0, 1.0, "pass e.g. depth_dropout=0.05, or 0 for none",
                   " (the fraction of invalid depth pixels)", hi_open=True)
    if "position_jitter_m" in o:
        check_real("position_jitter_m", o["position_jitter_m"], 0.0, MAX_POSITION_JITTER_M,
                   "pass e.g. position_jitter_m=0.003 (the default)",
                   " m per axis (0.03 and less: around the grid points; up to 0.10, half the grid spacing: "
                   "anywhere between them)")
    if "start_lift_m" in o:
        check_real("start_lift_m", o["start_lift_m"], 0.0, MAX_START_LIFT_M,
                   "pass e.g. start_lift_m=0.09 (where the human pours start) or 0 (on the table)", " m")


# the numeric options, stored as float once checked (the values are unchanged)
REAL_OPTIONS = ("depth_noise_std", "depth_dropout", "position_jitter_m", "start_lift_m", "pour_amount")


def merge_options(defaults: dict, options: dict | None) -> dict:
    """The env's defaults updated with reset(options=...), checked. Keys LeRobot's evaluator
    adds for its own bookkeeping ("lerobot_*") are ignored; other unknown keys raise."""
    if options is not None and not isinstance(options, dict):
        _bad("options", options, "reset options must be a dict (or None)", "pass e.g. options={'configuration': 'A1->C1'}")
    opts = dict(defaults)
    if options:
        options = {k: v for k, v in options.items() if not str(k).startswith("lerobot_")}
        unknown = set(options) - set(opts)
        if unknown:
            raise PourEnvError(f"unknown reset option(s) {sorted(unknown, key=str)}; valid: {sorted(opts)}")
        if options.get("fill") is not None and "n_grains" in options:
            raise PourEnvError(f"reset options give both fill={options['fill']!r} and n_grains={options['n_grains']!r}; "
                               "give one: fill is the share of the bottle's capacity, n_grains the count")
        if "n_grains" in options:  # a count given for this episode replaces the env's fill level
            opts["fill"] = None
        opts.update(options)
    check_options(opts)
    if any(k in opts for k in perturbations.NAMES):
        opts.update(perturbations.check(opts))
    if opts.get("fill") is not None:
        opts["fill"] = float(opts["fill"])
        opts["n_grains"] = grains_for_fill(opts["fill"], opts.get("bottle", "original"))
    opts["n_grains"] = int(opts["n_grains"])
    for k in REAL_OPTIONS:
        if k in opts:
            opts[k] = float(opts[k])
    return opts
