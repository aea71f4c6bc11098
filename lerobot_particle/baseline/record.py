"""``lerobot-particle record-robot-demos``: scripted, varied Franka pours -> a LeRobotDataset.

Each demonstration resets ``gym_pour/PourFranka-v0`` (bottle already grasped ``start_lift_m``
above its grid point), plans the scripted oracle pour with a per-demonstration
:class:`gym_pour.oracle.OracleVariation` drawn from a seeded generator, and executes it
through ``env.step`` at the env's control rate (10 Hz). Frame t holds the observation
*before* action t; ``observation`` picks what it sees:

- ``"images"`` (the visual baseline): ``observation.images.front`` / ``observation.images.side``:
  uint8 RGB (S, S, 3), the env's camera and a fixed side camera
  (``gym_pour.perception.EXTRA_CAMERAS["side"]``);
- ``"state"`` (the privileged baseline): no images but ``observation.environment_state``
  float32 (14,): the bottle's then the cup's true pose, x, y, z (m, world) + quaternion wxyz
  each (the env's ``privileged_state`` observation, ``gym_pour.spaces.ENVIRONMENT_STATE_NAMES``);
  the side camera is not rendered;
- both: ``observation.state`` float32 (14,): the env's ``agent_pos``, TCP position (m, world) +
  quaternion wxyz + the 7 joint angles (rad), as the env hands it to ``lerobot-eval``;
- ``action`` float32 (7,): the bottle's target pose in the world frame (m + wxyz), the env's
  ``action_frame="world"`` action;
- ``task``: the env's task description.

Only demonstrations that end "perfect" or "near" with no infeasibility and no simulation
fault are kept. ``meta/robot_demos.json`` lists each kept demonstration's configuration,
seed, variation and grade. The dataset is written to ``<output>.partial`` and moved into
place only when complete.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field

import numpy as np

from ..data.atomic_write import begin_write, discard_partial, finish_write
from ..data.errors import ParticleDataError
from ..evaluation.protocol import START_LIFT_M

ENV_ID = "gym_pour/PourFranka-v0"
#: the full task's env (protocol "full"): TCP pose + gripper actions, the bottle free on the table
FULL_ENV_ID = "gym_pour/PourFrankaFull-v0"
PROTOCOLS = ("lifted", "full")
KEPT_OUTCOMES = ("perfect", "near")
META_FILE = "meta/robot_demos.json"
CAMERAS = ("front", "side")
#: what a demonstration's frames observe: the cameras (visual baseline) or the objects' true poses
OBSERVATIONS = ("images", "state")
DEFAULT_REPO_IDS = {"images": "local/pour_franka_visual", "state": "local/pour_franka_state"}
POSE_NAMES = ["x", "y", "z", "qw", "qx", "qy", "qz"]
#: observation.state: the env's agent_pos, tool pose then the arm's joint angles (rad)
STATE_NAMES = [f"tcp_{n}" for n in POSE_NAMES] + [f"joint{i}" for i in range(1, 8)]
#: the full task's: + the gripper's mean finger opening (m); its action: the TCP pose + the gripper command
FULL_STATE_NAMES = STATE_NAMES + ["gripper_opening_m"]
FULL_ACTION_NAMES = [f"tcp_{n}" for n in POSE_NAMES] + ["gripper"]


class RobotDemoError(ParticleDataError):
    """Recording robot demonstrations failed (bad options, too few successful pours)."""


def _baseline_configurations() -> list[str]:
    from gym_pour.scene import CONFIGURATIONS

    moves = {("A", "B"), ("A", "C"), ("B", "C")}
    return [c.name for c in CONFIGURATIONS if (c.bottle_position[0], c.cup_position[0]) in moves]


# The thesis' baseline subset: bottle column A -> cup column B, A -> C, B -> C, both rows (12).
BASELINE_CONFIGURATIONS: tuple[str, ...] = tuple(_baseline_configurations())


@dataclass
class RecordConfig:
    """What to record; sizes in pixels, lengths in metres."""

    num_demos: int = 50
    seed: int = 0
    configurations: list | None = None  # names or indices; None: BASELINE_CONFIGURATIONS, cycled
    image_size: int = 96  # square S x S images from both cameras
    appearance: str = "default"
    start_lift_m: float = START_LIFT_M
    n_grains: int = 60
    cup: str = "original"
    bottle: str = "original"
    vary: bool = True  # False: the plain oracle (only the objects' reset jitter varies)
    extra_steps: int = 5  # hold the last pose this many steps after the plan
    max_attempts: int | None = None  # None: 3 x num_demos + 5
    variation_ranges: dict = field(default_factory=dict)  # kwargs of OracleVariation.sample
    observation: str = "images"  # "images": both cameras; "state": the objects' true poses, no images
    # "lifted": the bottle starts in the hand, actions are its world poses (7,); "full": the arm grasps it
    # from the table (gym_pour's FullTaskOracle), actions are the TCP's world pose + the gripper (8,)
    protocol: str = "lifted"

    def check(self) -> None:
        from gym_pour import PourEnvError, get_configuration
        from gym_pour.scene import appearance_spec

        if self.observation not in OBSERVATIONS:
            raise RobotDemoError(f"unknown observation {self.observation!r}; valid: {', '.join(OBSERVATIONS)} "
                                 f"('images': both cameras, for the visual baseline; 'state': the objects' true "
                                 f"poses and no images, for the privileged baseline)")
        if self.protocol not in PROTOCOLS:
            raise RobotDemoError(f"unknown protocol {self.protocol!r}; valid: {', '.join(PROTOCOLS)} ('full': the arm "
                                 f"grasps the bottle from the table; 'lifted': it starts in the hand)")
        if self.num_demos < 1:
            raise RobotDemoError(f"num_demos must be >= 1, got {self.num_demos}")
        if not 8 <= self.image_size <= 480:
            raise RobotDemoError(f"image_size must be in 8..480 pixels, got {self.image_size}")
        try:
            for c in self.configurations or ():
                get_configuration(c)
            appearance_spec(self.appearance)
        except PourEnvError as exc:
            raise RobotDemoError(str(exc)) from None


def robot_demo_features(image_size: int, observation: str = "images", protocol: str = "lifted") -> dict:
    """LeRobot ``features`` of a robot demonstration dataset: with S x S images of both cameras
    (``observation="images"``) or with the objects' true poses (``"state"``); the full task's
    (``protocol="full"``) state and action carry the gripper."""
    from gym_pour.spaces import ENVIRONMENT_STATE_NAMES

    img = {"dtype": "image", "shape": (image_size, image_size, 3), "names": ["height", "width", "channel"]}
    pose = {"dtype": "float32", "shape": (7,), "names": list(POSE_NAMES)}
    if observation == "state":
        feats = {"observation.environment_state": {"dtype": "float32", "shape": (len(ENVIRONMENT_STATE_NAMES),),
                                                   "names": list(ENVIRONMENT_STATE_NAMES)}}
    else:
        feats = {f"observation.images.{c}": dict(img) for c in CAMERAS}
    state = FULL_STATE_NAMES if protocol == "full" else STATE_NAMES
    feats["observation.state"] = {"dtype": "float32", "shape": (len(state),), "names": list(state)}
    feats["action"] = ({"dtype": "float32", "shape": (8,), "names": list(FULL_ACTION_NAMES)} if protocol == "full"
                       else dict(pose))
    return feats


def make_env(cfg: RecordConfig):
    """The Franka env of the recording: both cameras in the observation ("images"), or only the
    front camera the env always renders plus the objects' true poses ("state")."""
    import gymnasium as gym

    import gym_pour  # noqa: F401 - registers the envs

    s = cfg.image_size
    observed = {"privileged_state": True} if cfg.observation == "state" else {"pixels_cameras": CAMERAS}
    lift = {} if cfg.protocol == "full" else {"start_lift_m": cfg.start_lift_m}
    return gym.make(FULL_ENV_ID if cfg.protocol == "full" else ENV_ID, image_size=(s, s), appearance=cfg.appearance,
                    n_grains=cfg.n_grains, cup=cfg.cup, bottle=cfg.bottle, render_size=(s, s), action_frame="world",
                    **lift, **observed)


def _observed(obs: dict) -> dict:
    """A frame's observation features from an env observation (make_env's, either mode)."""
    if "environment_state" in obs:
        seen = {"observation.environment_state": obs["environment_state"].astype(np.float32)}
    else:
        seen = {f"observation.images.{c}": obs["pixels"][c] for c in CAMERAS}
    return {**seen, "observation.state": obs["agent_pos"].astype(np.float32)}


def run_demo(env, seed: int, configuration, variation, extra_steps: int = 5):
    """One varied oracle pour; returns (frames, final info). Frames are dicts without "task"."""
    from gym_pour.oracle import plan_oracle

    obs, info = env.reset(seed=seed, options={"configuration": configuration})
    if info.get("infeasible"):
        return [], info
    if getattr(env.unwrapped, "full_task", False):
        from gym_pour.oracle import FullTaskOracle

        oracle, frames = FullTaskOracle(env, variation, extra_steps), []
        while (act := oracle.act(info)) is not None:
            frames.append({**_observed(obs), "action": np.asarray(act, dtype=np.float32)})
            obs, _, terminated, truncated, info = env.step(act)
            if terminated or truncated:
                break
        return frames, info
    acts = plan_oracle(env, variation=variation)
    frames = []
    for act in list(acts) + [acts[-1]] * extra_steps:
        frames.append({**_observed(obs), "action": np.asarray(act, dtype=np.float32)})
        obs, _, terminated, truncated, info = env.step(act)
        if terminated or truncated:
            break
    return frames, info


def _kept(info) -> bool:
    """A successful pour with no infeasibility or fault; in the full task also the bottle put back upright."""
    return (info.get("outcome") in KEPT_OUTCOMES and not info.get("infeasible") and not info.get("sim_fault")
            and info.get("placed_upright", True))


def record_robot_demos(output, cfg: RecordConfig | None = None, repo_id: str | None = None,
                       overwrite: bool = False, log=None):
    """Record ``cfg.num_demos`` successful varied oracle pours into a LeRobotDataset at ``output``.

    ``repo_id`` None: ``DEFAULT_REPO_IDS[cfg.observation]``.

    Returns (dataset, stats) with stats = {"seconds", "attempts", "kept", "rejected": {reason: n}}.
    Raises RobotDemoError when ``max_attempts`` pass before enough pours succeed (nothing is left
    on disk then).
    """
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from gym_pour import get_configuration
    from gym_pour.oracle import OracleVariation

    cfg = cfg or RecordConfig()
    cfg.check()
    repo_id = repo_id or DEFAULT_REPO_IDS[cfg.observation]
    configs = [get_configuration(c).name for c in (cfg.configurations or BASELINE_CONFIGURATIONS)]
    budget = cfg.max_attempts if cfg.max_attempts is not None else 3 * cfg.num_demos + 5
    root, partial = begin_write(output, overwrite)
    rng = np.random.default_rng(cfg.seed)
    env = make_env(cfg)
    task = env.unwrapped.task_description
    t0 = time.perf_counter()
    ds, kept, rejected, attempts = None, [], {}, 0
    try:
        ds = LeRobotDataset.create(repo_id, fps=round(env.unwrapped.control_hz),
                                   features=robot_demo_features(cfg.image_size, cfg.observation, cfg.protocol),
                                   root=partial,
                                   robot_type="franka", use_videos=False)
        while len(kept) < cfg.num_demos:
            if attempts >= budget:
                raise RobotDemoError(
                    f"only {len(kept)} of {cfg.num_demos} demonstrations succeeded in {attempts} attempts "
                    f"(rejected: {rejected}); raise max_attempts (--max-attempts) or check the configurations")
            configuration = configs[len(kept) % len(configs)]  # cycle; retry a failed one
            seed = cfg.seed + attempts
            var = OracleVariation.sample(rng, **cfg.variation_ranges) if cfg.vary else OracleVariation()
            attempts += 1
            frames, info = run_demo(env, seed, configuration, var, cfg.extra_steps)
            if not _kept(info) or not frames:
                why = info.get("infeasible") or info.get("sim_fault") or info.get("outcome", "?")
                rejected[why] = rejected.get(why, 0) + 1
                if log:
                    log(f"attempt {attempts}: {configuration} seed {seed} rejected ({why})")
                continue
            for f in frames:
                ds.add_frame({**f, "task": task})
            ds.save_episode()
            kept.append({"episode_index": len(kept), "configuration": configuration, "seed": seed,
                         "frames": len(frames), "outcome": info["outcome"], "grains": dict(info["grains"]),
                         "variation": var.to_dict()})
            if log:
                log(f"demo {len(kept)}/{cfg.num_demos}: {configuration} seed {seed} {info['outcome']} "
                    f"({len(frames)} frames, {time.perf_counter() - t0:.0f} s)")
        ds.finalize()
        seconds = time.perf_counter() - t0
        # "state": no cameras and an "observation" key (the images mode's file keeps its keys)
        seen = {"cameras": [], "observation": "state"} if cfg.observation == "state" else {"cameras": list(CAMERAS)}
        meta = {"env": FULL_ENV_ID if cfg.protocol == "full" else ENV_ID, **seen, "image_size": cfg.image_size,
                "appearance": cfg.appearance, "protocol": cfg.protocol,
                "start_lift_m": 0.0 if cfg.protocol == "full" else cfg.start_lift_m, "seed": cfg.seed,
                "configurations": configs, "vary": cfg.vary,
                "kept_outcomes": list(KEPT_OUTCOMES), "attempts": attempts, "rejected": rejected,
                "seconds": seconds, "episodes": kept}
        (partial / META_FILE).write_text(json.dumps(meta, indent=2))
    except BaseException:
        discard_partial(ds, partial)
        raise
    finally:
        env.close()
    finish_write(partial, root)
    stats = {"seconds": seconds, "attempts": attempts, "kept": len(kept), "rejected": rejected}
    return LeRobotDataset(repo_id, root=root), stats
