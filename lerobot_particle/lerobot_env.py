"""LeRobot's ``--env.type=pour``: points ``lerobot-eval`` at the ``gym_pour`` environments.

Like ``gym_aloha`` / ``gym_pusht``: ``package_name = "gym_pour"``, ``gym_id =
"gym_pour/<task>"``, so ``lerobot-eval --env.type=pour`` (default task ``PourFrankaFull-v0``, the
full task) imports ``gym_pour`` and calls ``gym.make`` with :attr:`PourEnvConfig.gym_kwargs`.

Observations reach the policy as ``observation.particles.bottle`` / ``observation.particles.cup``
(N, 3), ``observation.image`` and ``observation.state`` (and, with ``--env.privileged_state=true``,
``observation.environment_state``: the bottle's and the cup's true poses); the action is the held
object's pose (``action_frame="relative"``: the displacement since the episode's first frame,
which is what the particle policy plans; ``"absolute"``: a world pose), xyz + quaternion wxyz. In
the full task (``Pour*Full-v0``) the action is (8,): the TCP's world pose and the gripper command,
and ``observation.state`` ends with the gripper's opening.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGE, OBS_IMAGES, OBS_STATE

from .evaluation.protocol import EPISODE_STEPS, FULL_EPISODE_STEPS, START_LIFT_M

AGENT_POS_DIM = 14  # end-effector xyz + quaternion wxyz + 7 joints (zeros for the human); 6-joint arms: 13
ENV_STATE_DIM = 14  # privileged_state: bottle then cup pose, xyz (m, world) + quaternion wxyz each


def agent_pos_dim(task: str | None) -> int:
    """observation.state's length for a gym_pour task: 7 + the arm's joints (the human: 7 + 7), + 1 (the
    gripper's opening) in the full task."""
    from gym_pour import robots
    from gym_pour.tasks import TASKS

    for t in TASKS:
        if task in (t.name, t.env_id) and t.robot is not None:
            return 7 + robots.ROBOTS[t.robot].n_joints + int(t.protocol == "full")
    return AGENT_POS_DIM


@EnvConfig.register_subclass("pour")
@dataclass
class PourEnvConfig(EnvConfig):
    task: str | None = "PourFrankaFull-v0"  # the full task; PourFranka-v0: the lifted protocol (thesis 5.2)
    fps: int = 10
    episode_length: int | None = None  # None: the task's (FULL_EPISODE_STEPS full, EPISODE_STEPS lifted)
    configuration: str = "A1->C1"
    cup: str = "original"
    bottle: str = "original"
    n_grains: int = 60
    n_particles: int = 64
    # None: the task's, "world" for the full task (the particle policy sends TCP poses), "relative" lifted
    action_frame: str | None = None
    observation_height: int = 120
    observation_width: int = 160
    depth_noise_std: float = 0.002
    obs_every: int = 1  # re-render the observation every k steps; 0: only at reset (open-loop policies)
    start_lift_m: float = START_LIFT_M  # metres; the lifted protocol's bottle starts grasped this high (thesis 5.2)
    appearance: str = "default"  # scene look: default | table_dark | table_texture | background | lighting
    # objects within this many metres (per axis) of their grid points; None: gym_pour's 0.003,
    # up to 0.10: off the grid (--env.position_jitter_m=0.10, what grid-eval --position-jitter sets)
    position_jitter_m: float | None = None
    # visual policies: e.g. ["front", "side"] -> observation.images.front / .side (the cameras
    # record-robot-demos records; set observation_height/width to the recorded size)
    cameras: list[str] = field(default_factory=list)
    # privileged policies (make baseline-privileged): the objects' true poses as
    # observation.environment_state (14,), what record-robot-demos --observation state records
    privileged_state: bool = False
    # perturbations of every episode (gym_pour/perturbations.py, docs/gym_pour.md), as JSON, e.g.
    # --env.cup_shift='{"offset_m": [0.05, 0], "at": "tilt_onset"}' --env.first_frame_noise=5
    cup_shift: str | None = None
    grasp_slip: str | None = None
    first_frame_noise: float | None = None
    # the amount asked (gym_pour's fill and pour_amount; None: n_grains grains, all poured) and the depth
    # frames of the camera above the cup that the closed loop watches it fill with (observation.cup_depth,
    # .cup_depth_camera, and the request as observation.pour_request: fill, share, grains)
    fill: float | None = None
    pour_amount: float = 1.0
    cup_depth: bool = False
    # where the objects stand ("grid", "table", "table_held_out": gym_pour/placement.py) and what stands in the way
    # ("box", "bottle", "shelf": gym_pour/obstacles.py; it turns on observation.scene_points, the scene cloud the
    # particle policy keeps clear of)
    placement: str = "grid"
    obstacle: str | None = None
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(default_factory=dict)

    @property
    def full_task(self) -> bool:
        """Whether the task is the full one (``Pour*Full-v0``: TCP pose + gripper actions)."""
        from gym_pour.tasks import TASKS

        return any(self.task in (t.name, t.env_id) and t.protocol == "full" for t in TASKS)

    def __post_init__(self):
        n = self.n_particles
        full = self.full_task
        if self.episode_length is None:
            self.episode_length = FULL_EPISODE_STEPS if full else EPISODE_STEPS
        if self.action_frame is None:
            self.action_frame = "world" if full else "relative"
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(8,) if full else (7,)),
            "particles.bottle": PolicyFeature(type=FeatureType.STATE, shape=(n, 3)),
            "particles.cup": PolicyFeature(type=FeatureType.STATE, shape=(n, 3)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(agent_pos_dim(self.task),)),
        }
        image = PolicyFeature(type=FeatureType.VISUAL, shape=(self.observation_height, self.observation_width, 3))
        if self.cameras:
            self.features.update({f"pixels/{c}": image for c in self.cameras})
        else:
            self.features["pixels"] = image
        if self.privileged_state:
            self.features["environment_state"] = PolicyFeature(type=FeatureType.ENV, shape=(ENV_STATE_DIM,))
        if self.cup_depth:
            from gym_pour.cameras import CUP_DEPTH_CAMERA, EXTRA_CAMERAS

            cam = EXTRA_CAMERAS[CUP_DEPTH_CAMERA]
            self.features.update(cup_depth=PolicyFeature(type=FeatureType.ENV, shape=(cam.height, cam.width)),
                                 cup_depth_camera=PolicyFeature(type=FeatureType.ENV, shape=(25,)),
                                 pour_request=PolicyFeature(type=FeatureType.ENV, shape=(3,)))
        if self.obstacle is not None:
            from gym_pour.env import SCENE_CLOUD_POINTS

            self.features.update(scene_points=PolicyFeature(type=FeatureType.ENV, shape=(SCENE_CLOUD_POINTS, 3)),
                                 scene_points_count=PolicyFeature(type=FeatureType.ENV, shape=(1,)))
        self.features_map = {
            ACTION: ACTION,
            "particles.bottle": "observation.particles.bottle",
            "particles.cup": "observation.particles.cup",
            "pixels": OBS_IMAGE,
            "agent_pos": OBS_STATE,
            "environment_state": OBS_ENV_STATE,
            **{f"pixels/{c}": f"{OBS_IMAGES}.{c}" for c in self.cameras},
            **{k: f"observation.{k}" for k in ("cup_depth", "cup_depth_camera", "pour_request") if self.cup_depth},
            **{k: f"observation.{k}" for k in ("scene_points", "scene_points_count") if self.obstacle is not None},
        }

    @property
    def gym_kwargs(self) -> dict:
        return {
            "configuration": self.configuration,
            "cup": self.cup,
            "bottle": self.bottle,
            "n_grains": self.n_grains,
            "n_particles": self.n_particles,
            "action_frame": self.action_frame,
            "image_size": (self.observation_height, self.observation_width),
            "depth_noise_std": self.depth_noise_std,
            "obs_every": self.obs_every,
            **({} if self.full_task else {"start_lift_m": self.start_lift_m}),
            "appearance": self.appearance,
            "pixels_cameras": tuple(self.cameras),
            "privileged_state": self.privileged_state,
            **({} if self.fill is None else {"fill": self.fill}),
            **({} if self.pour_amount == 1.0 else {"pour_amount": self.pour_amount}),
            **({"cup_depth": True} if self.cup_depth else {}),
            "max_episode_steps": self.episode_length,
            **({} if self.position_jitter_m is None else {"position_jitter_m": self.position_jitter_m}),
            **({} if self.placement == "grid" else {"placement": self.placement}),
            **({} if self.obstacle is None else {"obstacle": self.obstacle, "scene_cloud": True}),
            **perturbation_kwargs(self.cup_shift, self.grasp_slip, self.first_frame_noise),
        }


def perturbation_kwargs(cup_shift: str | dict | None, grasp_slip: str | dict | None,
                        first_frame_noise: float | None) -> dict:
    """The env's perturbation arguments from JSON text (or dicts); only those that are set.
    Bad JSON is a :class:`~lerobot_particle.errors.ParticleError` naming the option; the env
    checks the values themselves."""

    out = {}
    for name, value in (("cup_shift", cup_shift), ("grasp_slip", grasp_slip)):
        if value is None:
            continue
        if isinstance(value, str):
            value = _mapping(name, value)
        out[name] = value
    if first_frame_noise is not None:
        out["first_frame_noise"] = first_frame_noise
    return out


def _mapping(name: str, text: str):
    """A perturbation's value from JSON text, or from the Python form LeRobot's parser (draccus)
    leaves of it: draccus reads ``--env.cup_shift='{"offset_m": ...}'`` as a mapping first and
    hands the ``str`` field its ``repr``."""
    import ast

    from .errors import ParticleError

    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        try:
            return ast.literal_eval(text)
        except (ValueError, SyntaxError):
            raise ParticleError(f"{name}={text!r} is not JSON ({exc}); pass e.g. "
                                f"{name}='{PERTURBATION_EXAMPLES[name]}'") from None


PERTURBATION_EXAMPLES = {"cup_shift": '{"offset_m": [0.05, 0.0], "at": "tilt_onset"}',
                         "grasp_slip": '{"offset_m": [0.0, 0.0, -0.015], "rotation_deg": [0.0, 10.0, 0.0], "at": 30}'}
