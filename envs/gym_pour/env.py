"""PourEnv: the gymnasium environment behind the Pour*-v0 tasks (the lifted protocol and the human),
and the full task Pour*Full-v0 (``protocol="full"``; docs/gym_pour.md, "The full task").

The full task: the arm starts at home, the bottle stands free on the table and is held by the
gripper's contacts alone. Action float32 (8,) = the TCP's target pose (x, y, z in m, quaternion w, x,
y, z; world frame, or with ``action_frame="relative"`` its displacement since the first frame) and
the gripper command in [0, 1] (0 open, 1 closed); ``agent_pos`` ends with the gripper's opening (m);
the info adds the hold (grading.GraspMonitor), ``placed_upright`` and ``task_success``. The rest
of this docstring describes the lifted protocol.

Action (all three envs): float32 (7,) = target pose of the held bottle in the world frame,
absolute: x, y, z of the bottle frame origin (centre of its base, metres) followed by its
orientation as a quaternion w, x, y, z. The quaternion is normalised by the env; one whose
norm is below 1e-3 raises PourEnvError (with `strict_quaternion=True`, any norm off 1 by more
than 1e-3 raises). Positions outside the action box are clipped to it and reported as
infeasible ("out_of_workspace"). The robot envs map the target through the grasp transform
to a TCP target, spline it over the control period and track it with the operational-space
controller at 500 Hz. PourHuman-v0 ignores the action's value (its scripted demonstrator
moves the bottle); the action must still have the right shape and be finite.

Observation (Dict): "particles.bottle", "particles.cup": (n_particles, 3) float32 world-frame
points (m) perceived by the camera (segmentation mask + noisy depth lifted with K);
"pixels": (H, W, 3) uint8 RGB of the same camera; "agent_pos": (14,) float32 = TCP (human:
hand) position (3, m) + quaternion wxyz (4) + arm joint angles (7, rad; zeros for the human);
with `privileged_state=True` also "environment_state": (14,) float32 = the bottle's and the
cup's true poses (x, y, z in m, world + quaternion wxyz each), the privileged baseline's input.

Info: grains (in_cup, in_bottle, spilled, total, moving), outcome, is_success, settled,
sim_fault, T_world_bottle, T_world_cup; robots: infeasible, infeasible_step, feasible,
collision, T_world_tcp, q; human: phase, T_world_hand and at reset phase_boundaries,
demo_params. Reward: 1.0 while is_success, else 0.0. Full spec: docs/gym_pour.md.
"""

from __future__ import annotations

from typing import ClassVar

import gymnasium as gym
import mujoco
import numpy as np

from . import grading, perturbations, scene, tasks
from .cameras import CUP_DEPTH_CAMERA, EXTRA_CAMERAS, Camera, CameraRig, above_cup
from .drivers import GRIPPER_CLOSED_COMMAND, make_driver
from .errors import PourEnvError
from .obstacles import obstacle_pose
from .perception import noisy_depth
from .placement import TablePlacement, draw_table_placement
from .pour_geometry import DeepestTilt, deepest_tilt_offset, pour_direction
from .sim import Simulation
from .spaces import action_space, decode_action, decode_tcp_action, environment_state, observation_space
from .tasks import PROTOCOLS, TASK_DESCRIPTION, merge_options, task_for
from .transforms import make_T, mat_to_quat, transform_points

SETTLE_S = 0.4  # the grains start on a loose lattice in the held bottle and settle before step 0


def _copy_obs(obs: dict) -> dict:
    return {k: _copy_obs(v) if isinstance(v, dict) else v.copy() for k, v in obs.items()}


#: points of the scene cloud (scene_cloud=True): every obstacle's visible face, about 1 cm apart
SCENE_CLOUD_POINTS = 256


class PourEnv(gym.Env):
    """Pouring grains from a hollow bottle into a hollow cup, graded by counting grains.

    Parameters (also reset(options=...) keys where marked *):
      robot: None (human demonstrator), "franka" or "kinova".
      cup*: "original" | "white" | "green" | "yellow";  bottle*: "original" | "tall".
      configuration*: name like "A1->C1" or index 0..23 (scene.configuration_names()).
      n_grains*: number of r = 5 mm grains (default 60).
      fill*: the fill level instead of n_grains: the share of the bottle's grain capacity, 0.2..1
        (scene.grain_capacity: 189 grains in the original bottle, 153 in the tall one; default None:
        n_grains). info["fill"] is the episode's level.
      pour_amount*: the share of the bottle's content to pour, 0.1..1 (default 1: all of it). The
        human demonstrator tilts back once that much has left the bottle; info["amount"] grades
        the cup's content against it (grading.amount_grade) beside the outcome of every pour.
      n_particles: points per perceived object cloud (default 64).
      control_hz: action rate (default 10 Hz; physics at 500 Hz).
      image_size: (H, W) of the camera (default (120, 160)); render_size: (H, W) of render().
      depth_noise_std*: depth noise std at 1 m (m, grows with depth^2; default 0.002).
      depth_dropout*: fraction of invalid depth pixels (default 0).
      obs_every: refresh the rendered observation every k steps (1 = every step, 0 = only at
        reset; stale observations are reported with info["obs_age"]).
      position_jitter_m*: uniform jitter of both objects around their grid points (default 3 mm;
        up to 0.10 m, half the grid spacing: anywhere between the grid points; info["placement"]).
      placement*: "grid" (the default: the configuration's grid points, jittered by position_jitter_m),
        "table" (both objects anywhere on about 60 x 40 cm of the table, 15-45 cm apart, neither in the
        held-out far left corner) or "table_held_out" (the cup in that corner); a table placement's
        configuration is named "table" (placement.py).
      obstacle*: None, or what stands in the way (obstacles.py): "box" (between the bottle and the cup),
        "bottle" (a second one beside the cup) or "shelf" (a board above the path); info["obstacle"] counts
        the time the bottle, the arm or the hand touched it.
      scene_cloud: True adds "scene_points" (SCENE_CLOUD_POINTS, 3) float32 m and "scene_points_count" (1,):
        the depth points over the table not on the bottle, the cup, the grains or the robot (what stands in
        the way, as the camera sees it), the first count real, the rest zeros.
      start_lift_m*: robot envs: the bottle starts grasped this high above its grid point
        (default 0: standing on the table). Thesis 5.2 evaluates the pour with the bottle
        already in the hand; 0.09 m is where the human demonstrations' *pour* phase starts.
      appearance*: visual scene variant, a name in scene.APPEARANCES ("default", "plain",
        "table_dark", "table_texture", "background", "lighting"); physics is the same for all.
        All but "plain" (the original scene) print a trackable label on the bottle and cup.
      extra_cameras: additional fixed RGB cameras (names in cameras.EXTRA_CAMERAS, e.g.
        "side", or Camera objects), rendered on demand with render_rgb(); not in the obs.
      cup_shift*, grasp_slip*, first_frame_noise*: perturbations of every episode (default None:
        none); see perturbations.py. As constructor arguments they reach ``lerobot-eval``
        (``--env.cup_shift=...``), as reset options a single episode.
      pixels_cameras: e.g. ("front", "side"): observation "pixels" becomes a dict of these
        cameras' RGB images at image_size (LeRobot: observation.images.<name>), for visual
        policies; named extra cameras are added. Default (): "pixels" is the front camera's image.
      strict_quaternion: raise on any non-unit quaternion instead of normalising.
      action_frame: "world" (alias "absolute"): the action is the bottle's target pose in the
        world frame. "relative": the action is the rigid displacement D of the bottle since
        the episode's first frame, in the world frame (target = D · T_world_bottle(0)): what
        an object-centric planner such as the particle policy produces without knowing the
        env's bottle frame.
      protocol: "lifted" (the bottle starts in the hand; the Pour*-v0 robot tasks) or "full" (grasp it
        from the table, pour, put it back; Pour*Full-v0): see the module docstring.
      privileged_state: True adds "environment_state" to the observation: float32 (14,) = the
        bottle's true pose (x, y, z of its base centre in metres, world frame, + quaternion
        qw, qx, qy, qz) then the cup's (spaces.ENVIRONMENT_STATE_NAMES), the simulator's own
        poses as info["T_world_bottle"] / info["T_world_cup"] give them, refreshed with the rest
        of the observation (obs_every). For policies that see the objects' state, not images
        (LeRobot: observation.environment_state). Default False: the observation is unchanged.

    Its parts: sim.Simulation (model, data, grains, rendering, perceived clouds), an agent
    driver (drivers.ArmDriver with its feasibility.FeasibilityMonitor, or drivers.HumanDriver)
    and grading.FaultMonitor; tasks and reset options: tasks.py; spaces: spaces.py.
    """

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, robot=None, cup="original", bottle="original", configuration="A1->C1",
                 n_grains=scene.DEFAULT_N_GRAINS, n_particles=64, control_hz=10, image_size=(120, 160),
                 render_size=(240, 320), depth_noise_std=0.002, depth_dropout=0.0, obs_every=1,
                 position_jitter_m=0.003, start_lift_m=0.0, strict_quaternion=False, render_mode="rgb_array",
                 action_frame="world", appearance="default", extra_cameras=(), pixels_cameras=(), cup_shift=None,
                 grasp_slip=None, first_frame_noise=None, privileged_state=False, protocol="lifted", fill=None,
                 pour_amount=1.0, cup_depth=False, placement="grid", obstacle=None, scene_cloud=False):
        if not isinstance(protocol, str) or protocol not in PROTOCOLS:
            raise PourEnvError(f"unknown protocol {protocol!r}; valid: 'full' (grasp the bottle from the table, pour, "
                               f"put it back: the gym_pour/Pour*Full-v0 tasks) or 'lifted' (the bottle starts in the hand: "
                               f"the thesis' protocol, the Pour*-v0 tasks)")
        if protocol == "full" and robot is None:
            raise PourEnvError("protocol='full' is a robot task; the human demonstrator (PourHuman-v0) has no gripper")
        self.protocol = protocol
        if not isinstance(action_frame, str) or action_frame not in ("world", "absolute", "relative"):
            raise PourEnvError(f"unknown action_frame {action_frame!r}; valid: 'world' (= 'absolute'): the "
                               f"bottle's target pose in the world frame, or 'relative': its displacement "
                               f"since the first frame")
        self.action_frame = "relative" if action_frame == "relative" else "world"
        self.task = task_for(robot, protocol).name  # raises for an unknown robot
        if render_mode not in (None, "rgb_array"):
            raise PourEnvError(f"unknown render_mode {render_mode!r}; valid: 'rgb_array', None")
        # every argument is checked before anything is built (tasks.py)
        if fill is not None and n_grains != scene.DEFAULT_N_GRAINS:
            raise PourEnvError(f"both fill={fill!r} and n_grains={n_grains!r} given; give one: fill is the share of "
                               "the bottle's grain capacity, n_grains the count")
        self.defaults = dict(cup=cup, bottle=bottle, configuration=configuration, n_grains=n_grains, fill=fill,
                             pour_amount=pour_amount,
                             depth_noise_std=depth_noise_std, depth_dropout=depth_dropout,
                             position_jitter_m=position_jitter_m, placement=placement, obstacle=obstacle,
                             start_lift_m=start_lift_m,
                             appearance=appearance,
                             cup_shift=cup_shift, grasp_slip=grasp_slip, first_frame_noise=first_frame_noise)
        self.defaults = merge_options(self.defaults, None)
        self.n_particles = tasks.check_n_particles(n_particles)
        self.n_substeps = tasks.check_control_hz(control_hz, scene.TIMESTEP_S)
        image_size = tasks.check_size("image_size", image_size)
        render_size = tasks.check_size("render_size", render_size)
        self.obs_every = tasks.check_obs_every(obs_every)
        self.strict_quaternion = tasks.check_bool("strict_quaternion", strict_quaternion)
        self.privileged_state = tasks.check_bool("privileged_state", privileged_state)
        self.cup_depth = tasks.check_bool("cup_depth", cup_depth)
        self.scene_cloud = tasks.check_bool("scene_cloud", scene_cloud)
        extra_cameras = tasks.check_camera_names("extra_cameras", extra_cameras)
        valid_pixels = {"front", *EXTRA_CAMERAS, *(c if isinstance(c, str) else getattr(c, "name", c)
                                                   for c in extra_cameras)}
        self.pixels_cameras = tasks.check_camera_names("pixels_cameras", pixels_cameras, valid_pixels)
        self.robot_name = robot
        self.render_mode = render_mode
        self.control_hz = float(control_hz)
        self.metadata = dict(self.metadata, render_fps=int(round(control_hz)))
        self._driver = make_driver(robot, self.control_hz, self.n_substeps, protocol)
        self.full_task = protocol == "full" and robot is not None
        self.robot = self._driver.spec  # robots.RobotSpec, None for the human
        self.camera = Camera(width=int(image_size[1]), height=int(image_size[0]))
        extra = list(extra_cameras) + [c for c in self.pixels_cameras
                                        if c != self.camera.name and c not in extra_cameras]
        if self.cup_depth and CUP_DEPTH_CAMERA not in extra:
            extra.append(CUP_DEPTH_CAMERA)
        self._sim = Simulation(CameraRig(self.camera, extra, render_size))
        self.extra_cameras = self._sim.cameras.extra
        self.render_size = self._sim.cameras.render_size
        self.task_description = TASK_DESCRIPTION
        self.observation_space = observation_space(self.n_particles, image_size, self.pixels_cameras,
                                                   self.privileged_state,
                                                   n_joints=7 if self.robot is None else
                                                   self.robot.n_joints + int(self.full_task),
                                                   cup_depth_size=self._cup_depth_camera_size(),
                                                   scene_cloud_points=SCENE_CLOUD_POINTS if self.scene_cloud else 0)
        self.action_space = action_space(self.action_frame, gripper=self.full_task)
        self._obs = None

    # ------------------------------------------------------------------ the parts' state
    model = property(lambda self: self._sim.model, doc="mujoco.MjModel of the current scene variant.")
    data = property(lambda self: self._sim.data, doc="mujoco.MjData of the episode.")
    cup_spec = property(lambda self: self._sim.cup_spec, doc="scene.CupSpec of the episode.")
    bottle_spec = property(lambda self: self._sim.bottle_spec, doc="scene.BottleSpec of the episode.")
    n_grains = property(lambda self: self._sim.n_grains, doc="Number of grains of the episode.")
    T_world_cup = property(lambda self: self._sim.T_world_cup, doc="4x4 pose of the cup frame (base centre).")
    T_bottle_tcp = property(lambda self: self._driver.T_bottle_tcp, doc="Robot envs: 4x4 grasp, TCP in the bottle frame.")
    _geom_label = property(lambda self: self._sim.geom_label, doc="Segmentation label per geom id (tests).")
    _tcp_site = property(lambda self: self._driver.tcp_site, doc="Robot envs: site id of the TCP (tests).")

    # ------------------------------------------------------------------ reset
    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        opts = self.options = merge_options(self.defaults, options)
        table = opts["placement"] != "grid"
        self.configuration = None if table else scene.get_configuration(opts["configuration"])
        sim, driver = self._sim, self._driver
        perturb = self._perturb = perturbations.EpisodePerturbations(opts, sim, driver, self.robot is not None)
        if sim.build(driver, opts["cup"], opts["bottle"], opts["n_grains"], opts["appearance"],
                     movable_cup=opts["cup_shift"] is not None, obstacle=opts["obstacle"]):
            driver.bind(sim)
        rng = self.np_random
        sim.reset_episode()
        if table:
            cup_xy, bottle_xy = draw_table_placement(rng, opts["placement"])
            self.configuration = TablePlacement(tuple(map(float, bottle_xy)), tuple(map(float, cup_xy)))
        else:
            cup_xy, bottle_xy = self._placement(rng, opts["position_jitter_m"])
        perturb.place_cup(cup_xy)
        sim.place_cup(cup_xy)
        if opts["obstacle"]:
            sim.place_obstacle(obstacle_pose(opts["obstacle"], bottle_xy, cup_xy, scene.bottle_spec(opts["bottle"]).body_outer_radius_m,
                                             self.cup_spec.outer_radius_m, rng))
        self._obstacle_contact_steps = 0
        if self.cup_depth:
            sim.aim_camera(above_cup(sim.cameras.get(CUP_DEPTH_CAMERA), cup_xy, bottle_xy))
        lift = float(opts["start_lift_m"])
        driver.check_start_lift(lift)
        self.T_world_bottle_start = make_T(np.eye(3), [bottle_xy[0], bottle_xy[1], 0.0005 + lift])
        self.step_count = 0
        self.time_s = 0.0
        self.sim_fault = ""
        self._terminated = ""  # why the episode terminated ("" while it runs)
        self._obs_age = 0
        self._t_in_seg = 0.0
        # the human's cue: the grains out of the bottle when it tilts back (None: all it can pour)
        driver.pour_out_grains = None if opts["pour_amount"] >= 1.0 else opts["pour_amount"] * opts["n_grains"]
        info = driver.reset(sim, self.T_world_bottle_start, self.configuration, rng)
        mujoco.mj_forward(sim.model, sim.data)
        pts = scene.grain_start_positions_bottle(self.bottle_spec, self.n_grains, rng)
        sim.place_grains(transform_points(sim.T_world_bottle(), pts))
        self.monitor = grading.FaultMonitor(self.cup_spec, self.bottle_spec, scene.TABLE_HALF_EXTENT_M,
                                            scene.TABLE_CENTER_XY_M, scene.FLOOR_Z_M)
        for _ in range(int(SETTLE_S / scene.TIMESTEP_S)):
            self._physics_step(hold=True)
        sim.data.time = 0.0
        self.T_world_bottle_first = sim.T_world_bottle()  # the frame "relative" actions start from
        if self.full_task:  # the full task's "relative" actions move the TCP from its first pose
            self.T_world_tcp_first = self._driver.T_world_tcp()
            self.hold_monitor = grading.GraspMonitor(1.0 / self.control_hz)
        self._pour = DeepestTilt(self.bottle_spec, self.cup_spec, pour_direction(bottle_xy, cup_xy))
        self._pour.update(self.T_world_bottle_first, sim.T_world_cup, 0)
        self._pour_cup_first = sim.T_world_cup.copy()
        self._obs = self._observe(rng, perturb.fired_first_frame(opts["depth_noise_std"]))
        info.update(self._info())
        info["configuration"] = self.configuration.name
        info["placement"] = {"bottle_xy_m": [float(v) for v in bottle_xy], "cup_xy_m": [float(v) for v in cup_xy]}
        info["camera"] = self.camera_info()
        return _copy_obs(self._obs), info

    def _placement(self, rng, jitter_m: float):
        """Cup and bottle xy (m): the configuration's grid points jittered uniformly by up to
        ``jitter_m`` per axis; drawn again while the centres are closer than
        ``tasks.MIN_OBJECT_SEPARATION_M`` (only possible off the grid, above 3 cm)."""
        for _ in range(1000):
            cup_xy = self.configuration.cup_xy_m + rng.uniform(-jitter_m, jitter_m, 2)
            bottle_xy = self.configuration.bottle_xy_m + rng.uniform(-jitter_m, jitter_m, 2)
            if np.linalg.norm(cup_xy - bottle_xy) >= tasks.MIN_OBJECT_SEPARATION_M:
                return cup_xy, bottle_xy
        raise PourEnvError(f"no placement of {self.configuration.name} with position_jitter_m={jitter_m} keeps the "
                           f"objects {tasks.MIN_OBJECT_SEPARATION_M} m apart")

    # ------------------------------------------------------------------ stepping
    def _physics_step(self, hold=False):
        if self._perturb.active:
            self._perturb.before_physics_step(self.step_count, self._t_in_seg == 0.0, self.time_s, hold)
        self._driver.physics_step(self.time_s, self._t_in_seg, hold)
        if not hold and self._sim.obstacle is not None and self._sim.obstacle_touched():
            self._obstacle_contact_steps += 1
        if not hold:
            self.time_s += scene.TIMESTEP_S
            self._t_in_seg += scene.TIMESTEP_S

    def step(self, action):
        if self._obs is None:
            raise PourEnvError("call reset() before step()")
        if self._terminated:
            raise PourEnvError(f"step() after the episode terminated at step {self.step_count} ({self._terminated}); "
                               f"call reset() to start a new episode")
        if self.full_task:
            pos, quat, clipped, grip = decode_tcp_action(action, self.action_frame, self.strict_quaternion,
                                                         self.T_world_tcp_first)
            self._driver.command(pos, quat, clipped, self.step_count, gripper=grip)
        else:
            pos, quat, clipped = decode_action(action, self.action_frame, self.strict_quaternion,
                                               self.T_world_bottle_first)
            self._driver.command(pos, quat, clipped, self.step_count)
        self._t_in_seg = 0.0
        sim = self._sim
        for k in range(self.n_substeps):
            self._physics_step()
            if k % 2 == 1:  # FaultMonitor: at least every 4 ms
                d = sim.data
                finite = bool(np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel)))
                fault = self.monitor.check(d.xpos[sim.grain_body], sim.T_world_cup, sim.T_world_bottle(), finite)
                if fault:
                    self.sim_fault = fault
                    break
        if not self.sim_fault:
            self._driver.end_of_period(self.step_count)
            if self.full_task:
                drv = self._driver
                self.hold_monitor.update(drv.T_world_tcp(), sim.T_world_bottle(), drv.pads_touching_bottle(),
                                         drv.gripper_command >= GRIPPER_CLOSED_COMMAND)
        self.step_count += 1
        if not self.sim_fault:
            self._pour.update(sim.T_world_bottle(), sim.T_world_cup, self.step_count)
        terminated = bool(self.sim_fault) or self._driver.finished(self.time_s)
        if terminated:
            self._terminated = f"sim_fault {self.sim_fault}" if self.sim_fault else "the demonstration ended"
        if not self.sim_fault:
            if self.obs_every and self.step_count % self.obs_every == 0:
                self._obs = self._observe(self.np_random)
                self._obs_age = 0
            else:
                self._obs_age += 1
        info = self._info()
        obs = _copy_obs(self._obs)
        return obs, 1.0 if info["is_success"] else 0.0, terminated, False, info

    # ------------------------------------------------------------------ observation / info
    def _observe(self, rng, depth_noise_std=None):
        std = self.options["depth_noise_std"] if depth_noise_std is None else depth_noise_std
        obs, rgb = self._sim.observe_clouds(rng, self.n_particles, std, self.options["depth_dropout"],
                                            SCENE_CLOUD_POINTS if self.scene_cloud else 0)
        obs["pixels"] = rgb
        if self.pixels_cameras:
            size = (self.camera.height, self.camera.width)
            obs["pixels"] = {c: rgb if c == self.camera.name else self._sim.render_rgb(self._sim.cameras.get(c), size)
                             for c in self.pixels_cameras}
        p, qt, q = self._driver.agent_pose()
        obs["agent_pos"] = np.clip(np.concatenate([p, qt, q]), -2 * np.pi, 2 * np.pi).astype(np.float32)
        if self.privileged_state:
            obs["environment_state"] = environment_state(self._sim.T_world_bottle(), self._sim.T_world_cup)
        if self.cup_depth:
            cam = self._sim.cameras.get(CUP_DEPTH_CAMERA)
            depth = noisy_depth(self._sim.render_depth(cam), rng, std, self.options["depth_dropout"])
            obs["cup_depth"] = depth.astype(np.float32)
            obs["cup_depth_camera"] = np.concatenate([cam.K.ravel(), cam.T_world_cam.ravel()]).astype(np.float32)
            obs["pour_request"] = np.array([tasks.fill_of(self.n_grains, self.options["bottle"]),
                                            self.options["pour_amount"], self.n_grains], dtype=np.float32)
        return obs

    def _cup_depth_camera_size(self):
        """(H, W) of the cup_depth frames, None without them."""
        if not self.cup_depth:
            return None
        cam = self._sim.cameras.get(CUP_DEPTH_CAMERA)
        return cam.height, cam.width

    def _info(self):
        sim = self._sim
        info = {"T_world_bottle": sim.T_world_bottle(), "T_world_cup": sim.T_world_cup.copy(), "time_s": self.time_s,
                "sim_fault": self.sim_fault, "obs_age": self._obs_age, "particles_visible_px": dict(sim.visible),
                "pour_geometry": dict(self._pour.offset)}
        if self.sim_fault:
            # not graded; same keys as a graded step (-1 = unknown) so vectorised infos stack
            info.update(grains={"in_cup": -1, "in_bottle": -1, "spilled": -1, "total": self.n_grains, "moving": -1},
                        outcome="sim_fault", settled=False, is_success=False)
        else:
            g = self.grade()
            out = grading.outcome(g)
            # Graded once no grain is in flight. The bottle may still be tilted: the thesis
            # executes the pour alone (5.2), and a tilted, emptied bottle spills nothing more.
            settled = g["moving"] == 0
            info.update(grains=g, outcome=out, settled=bool(settled),
                        is_success=bool(grading.is_success(out) and settled))
        info["fill"] = tasks.fill_of(self.n_grains, self.options["bottle"])
        info["amount"] = grading.amount_grade(info["grains"], self.options["pour_amount"])
        if self._sim.obstacle is not None:  # physics steps in which the bottle, the arm or the hand touched it
            info["obstacle"] = {"kind": self._sim.obstacle.kind, "contact_s": self._obstacle_contact_steps * scene.TIMESTEP_S,
                                "touched": self._obstacle_contact_steps > 0}
        if self.sim_fault:  # the same keys, not graded
            info["amount"].update(in_cup=-1, error_grains=float("nan"), error_share=float("nan"), outcome="sim_fault")
        info.update(self._driver.info(self.time_s))
        if self.full_task:
            self._grade_hold(info)
        if self._perturb.active:
            info["perturbations"] = self._perturb.info()
        return info

    def _grade_hold(self, info: dict):
        """The full task's entries: "hold" (grading.GraspMonitor), "placed_upright", "task_success"
        (the pour succeeded and the bottle stands upright on the table, released, never dropped or
        knocked over); a failed pour's outcome names the hold's failure when there is one."""
        mon = self.hold_monitor
        placed = mon.placed_upright(self._sim.T_world_bottle(), info["pads_touching"])
        info["hold"] = mon.info()
        info["bottle_tilt_deg"] = grading.tilt_deg(self._sim.T_world_bottle())
        info["placed_upright"] = bool(placed)
        cause = mon.hold_outcome()
        if not info["is_success"] and cause and info["outcome"] != "sim_fault":
            info["outcome"] = cause
        info["task_success"] = bool(info["is_success"] and placed and not mon.dropped and not mon.knocked_over)

    # ------------------------------------------------------------------ public helpers
    def render_views(self, segmentation: bool = True):
        """(rgb uint8 (H, W, 3), depth float (H, W) m, labels int (H, W)) from the camera;
        labels follow scene.LABELS (None with ``segmentation=False``: one render less)."""
        return self._sim.render_views(segmentation)

    def info_T_world_bottle(self) -> np.ndarray:
        """4x4 pose of the bottle frame (base centre) in the world frame."""
        return self._sim.T_world_bottle()

    def pour_offset_of(self, T_world_bottle_seq) -> dict:
        """``info["pour_geometry"]`` for bottle poses (K, 4, 4) of this episode's scene that were not
        simulated (e.g. a plan's), against the cup as it stood at reset (gym_pour.pour_geometry)."""
        return deepest_tilt_offset(T_world_bottle_seq, self._pour_cup_first, self.bottle_spec, self.cup_spec,
                                   self._pour.direction)

    def grain_positions(self) -> np.ndarray:
        """(n_grains, 3) grain centres, world frame (m)."""
        return self._sim.grain_positions()

    def set_grain_positions(self, points_world, reset_fault_monitor: bool = True):
        """Teleport the grains (tests, scripted checks); velocities are zeroed. With
        reset_fault_monitor=False the teleport is seen by the fault monitor (a grain moved
        from inside a container to outside its wall is a fault)."""
        self._sim.place_grains(points_world)
        if reset_fault_monitor:
            self.monitor.reset()

    def grade(self) -> dict:
        """Current grain counts and outcome (see grading.py)."""
        sim = self._sim
        return grading.count_grains(sim.grain_positions(), sim.T_world_cup, sim.cup_spec, sim.T_world_bottle(),
                                    sim.bottle_spec, velocities=sim.grain_velocities())

    def camera_info(self) -> dict:
        """K (3x3, pixels), distortion (5,), T_world_cam (4x4, OpenCV camera frame), width, height."""
        return self.camera.info()

    def bottle_pose(self) -> np.ndarray:
        """Current bottle pose as an action-format 7-vector (x, y, z, qw, qx, qy, qz)."""
        T = self._sim.T_world_bottle()
        return np.concatenate([T[:3, 3], mat_to_quat(T[:3, :3])]).astype(np.float32)

    def hold_action(self) -> np.ndarray:
        """The action that keeps the agent where it is: the bottle's pose (lifted protocol, world
        frame) or, in the full task, the TCP's pose and the gripper's current command."""
        if not self.full_task:
            return self.bottle_pose()
        T = self._driver.T_world_tcp()
        return np.concatenate([T[:3, 3], mat_to_quat(T[:3, :3]), [self._driver.gripper_command]]).astype(np.float32)

    def render_rgb(self, camera_name: str, size=None) -> np.ndarray:
        """RGB uint8 (H, W, 3) of the current state from a named camera ("front" or one of
        extra_cameras); size = (H, W) pixels, default that camera's own size. Call after reset()."""
        cam = self._sim.cameras.get(camera_name)
        if self._obs is None:
            raise PourEnvError("call reset() before render_rgb()")
        return self._sim.render_rgb(cam, size)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return self._sim.render_frame()

    def close(self):
        self._sim.close()
