"""PourEnv: the gymnasium environment behind PourFranka-v0, PourKinova-v0 and PourHuman-v0.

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
hand) position (3, m) + quaternion wxyz (4) + arm joint angles (7, rad; zeros for the human).

Info: grains (in_cup, in_bottle, spilled, total, moving), outcome, is_success, settled,
sim_fault, T_world_bottle, T_world_cup; robots: infeasible, infeasible_step, feasible,
collision, T_world_tcp, q; human: phase, T_world_hand and at reset phase_boundaries,
demo_params. Reward: 1.0 while is_success, else 0.0. Full spec: docs/gym_pour.md.
"""

from __future__ import annotations

import math

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from . import grading, robots, scene
from .control import OperationalSpaceController, SegmentInterpolator
from .errors import PourEnvError
from .human import plan_human_demo
from .perception import EXTRA_CAMERAS, Camera, noisy_depth, object_points
from .transforms import inv_T, make_T, mat_to_quat, quat_to_mat, rotation_angle_between

WORKSPACE_LOW_M = np.array([-0.4, -0.8, -0.05])
WORKSPACE_HIGH_M = np.array([1.1, 0.8, 1.0])
POINTS_LOW_M = np.array([-1.0, -1.5, -1.0], dtype=np.float32)
POINTS_HIGH_M = np.array([2.0, 1.5, 2.0], dtype=np.float32)
SETTLE_S = 0.4
TASK_DESCRIPTION = "Pour the grains from the bottle into the cup."


def _copy_obs(obs: dict) -> dict:
    return {k: _copy_obs(v) if isinstance(v, dict) else v.copy() for k, v in obs.items()}


class PourEnv(gym.Env):
    """Pouring grains from a hollow bottle into a hollow cup, graded by counting grains.

    Parameters (also reset(options=...) keys where marked *):
      robot: None (human demonstrator), "franka" or "kinova".
      cup*: "original" | "white" | "green" | "yellow";  bottle*: "original" | "tall".
      configuration*: name like "A1->C1" or index 0..23 (scene.configuration_names()).
      n_grains*: number of r = 5 mm grains (default 60).
      n_particles: points per perceived object cloud (default 64).
      control_hz: action rate (default 10 Hz; physics at 500 Hz).
      image_size: (H, W) of the camera (default (120, 160)); render_size: (H, W) of render().
      depth_noise_std*: depth noise std at 1 m (m, grows with depth^2; default 0.002).
      depth_dropout*: fraction of invalid depth pixels (default 0).
      obs_every: refresh the rendered observation every k steps (1 = every step, 0 = only at
        reset; stale observations are reported with info["obs_age"]).
      position_jitter_m*: uniform jitter of both objects around their grid points (default 3 mm).
      start_lift_m*: robot envs: the bottle starts grasped this high above its grid point
        (default 0: standing on the table). Thesis 5.2 evaluates the pour with the bottle
        already in the hand; 0.09 m is where the human demonstrations' *pour* phase starts.
      appearance*: visual scene variant, a name in scene.APPEARANCES ("default", "table_dark",
        "table_texture", "background", "lighting"); physics is the same for all.
      extra_cameras: additional fixed RGB cameras (names in perception.EXTRA_CAMERAS, e.g.
        "side", or Camera objects), rendered on demand with render_rgb(); not in the obs.
      pixels_cameras: e.g. ("front", "side"): observation "pixels" becomes a dict of these
        cameras' RGB images at image_size (LeRobot: observation.images.<name>), for visual
        policies; named extra cameras are added. Default (): "pixels" is the front camera's image.
      strict_quaternion: raise on any non-unit quaternion instead of normalising.
      action_frame: "world" (alias "absolute"): the action is the bottle's target pose in the
        world frame. "relative": the action is the rigid displacement D of the bottle since
        the episode's first frame, in the world frame (target = D · T_world_bottle(0)): what
        an object-centric planner such as the particle policy produces without knowing the
        env's bottle frame.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, robot=None, cup="original", bottle="original", configuration="A1->C1",
                 n_grains=scene.DEFAULT_N_GRAINS, n_particles=64, control_hz=10, image_size=(120, 160),
                 render_size=(240, 320), depth_noise_std=0.002, depth_dropout=0.0, obs_every=1,
                 position_jitter_m=0.003, start_lift_m=0.0, strict_quaternion=False, render_mode="rgb_array",
                 action_frame="world", appearance="default", extra_cameras=(), pixels_cameras=()):
        if action_frame not in ("world", "absolute", "relative"):
            raise PourEnvError(f"unknown action_frame {action_frame!r}; valid: 'world' (= 'absolute'): the "
                               f"bottle's target pose in the world frame, or 'relative': its displacement "
                               f"since the first frame")
        self.action_frame = "relative" if action_frame == "relative" else "world"
        if robot not in (None, "franka", "kinova"):
            raise PourEnvError(f"unknown robot {robot!r}; valid: None (human), 'franka', 'kinova'")
        if render_mode not in (None, "rgb_array"):
            raise PourEnvError(f"unknown render_mode {render_mode!r}; valid: 'rgb_array', None")
        self.robot_name = robot
        self.posture_margin_cap, self.posture_elbow_weight = 0.6, 2.0  # start-posture choice
        self.grasp_roll_sign = 1.0  # +1: hand x axis points down the bottle; -1: rolled by pi
        self.robot = robots.ROBOTS[robot] if robot else None
        self.render_mode = render_mode
        self.n_particles = int(n_particles)
        self.control_hz = float(control_hz)
        self.metadata = dict(self.metadata, render_fps=int(round(control_hz)))
        self.n_substeps = int(round(1.0 / (control_hz * scene.TIMESTEP_S)))
        self.camera = Camera(width=int(image_size[1]), height=int(image_size[0]))
        self.pixels_cameras = tuple(pixels_cameras)
        extra = list(extra_cameras) + [c for c in self.pixels_cameras
                                        if c != self.camera.name and c not in extra_cameras]
        self.extra_cameras = self._resolve_cameras(extra)
        self.render_size = tuple(render_size)
        self.obs_every = int(obs_every)
        self.strict_quaternion = bool(strict_quaternion)
        self.defaults = dict(cup=cup, bottle=bottle, configuration=configuration, n_grains=int(n_grains),
                             depth_noise_std=float(depth_noise_std), depth_dropout=float(depth_dropout),
                             position_jitter_m=float(position_jitter_m), start_lift_m=float(start_lift_m),
                             appearance=appearance)
        self._check_options(self.defaults)
        self.task = "PourHuman-v0" if robot is None else ("PourFranka-v0" if robot == "franka" else "PourKinova-v0")
        self.task_description = TASK_DESCRIPTION

        n, (h, w) = self.n_particles, image_size
        pts = spaces.Box(np.tile(POINTS_LOW_M, (n, 1)), np.tile(POINTS_HIGH_M, (n, 1)), dtype=np.float32)
        q_hi = np.array([2 * math.pi] * 7, dtype=np.float32)
        agent_lo = np.concatenate([[-3, -3, -3], [-1] * 4, -q_hi]).astype(np.float32)
        self.observation_space = spaces.Dict({
            "particles.bottle": pts,
            "particles.cup": pts,
            "pixels": (spaces.Dict({c: spaces.Box(0, 255, (h, w, 3), dtype=np.uint8) for c in self.pixels_cameras})
                       if self.pixels_cameras else spaces.Box(0, 255, (h, w, 3), dtype=np.uint8)),
            "agent_pos": spaces.Box(agent_lo, -agent_lo, dtype=np.float32),
        })
        if self.action_frame == "relative":  # a displacement: the workspace's extent either way
            span = WORKSPACE_HIGH_M - WORKSPACE_LOW_M
            low, high = -span, span
        else:
            low, high = WORKSPACE_LOW_M, WORKSPACE_HIGH_M
        self.action_space = spaces.Box(np.concatenate([low, [-1] * 4]).astype(np.float32),
                                       np.concatenate([high, [1] * 4]).astype(np.float32), dtype=np.float32)
        self._models = {}
        self._key = None
        self._renderer = None
        self._render_renderer = None
        self._rgb_renderers = {}
        self._obs = None

    # ------------------------------------------------------------------ options / model
    @staticmethod
    def _check_options(o):
        scene.cup_spec(o["cup"])
        scene.bottle_spec(o["bottle"])
        scene.get_configuration(o["configuration"])
        scene.appearance_spec(o["appearance"])
        if not (isinstance(o["n_grains"], (int, np.integer)) and 1 <= o["n_grains"] <= 200):
            raise PourEnvError(f"n_grains must be an int in 1..200, got {o['n_grains']!r}")
        if o["depth_noise_std"] < 0 or not 0 <= o["depth_dropout"] < 1:
            raise PourEnvError("depth_noise_std must be >= 0 and depth_dropout in [0, 1)")
        if not 0.0 <= o["start_lift_m"] <= 0.3:
            raise PourEnvError(f"start_lift_m must be in [0, 0.3] m, got {o['start_lift_m']!r}")

    def _resolve_cameras(self, cams) -> list:
        out = []
        for c in cams:
            if isinstance(c, str):
                if c not in EXTRA_CAMERAS:
                    raise PourEnvError(f"unknown extra camera {c!r}; valid: {sorted(EXTRA_CAMERAS)} or a Camera")
                c = EXTRA_CAMERAS[c]
            if not isinstance(c, Camera):
                raise PourEnvError(f"extra_cameras entries must be names or perception.Camera, got {c!r}")
            out.append(c)
        names = [self.camera.name] + [c.name for c in out]
        if len(set(names)) != len(names):
            raise PourEnvError(f"camera names must be unique, got {names}")
        return out

    def _camera_xml(self) -> str:
        return "\n    ".join([self.camera.mjcf()] + [c.mjcf() for c in self.extra_cameras])

    def _offscreen(self):
        cams = [self.camera] + self.extra_cameras
        return (max([c.width for c in cams] + [self.render_size[1]]),
                max([c.height for c in cams] + [self.render_size[0]]))

    def _build(self, cup_name, bottle_name, n_grains, appearance="default"):
        key = (cup_name, bottle_name, n_grains, appearance)
        if key == self._key:
            return
        if key not in self._models:
            cup, bottle = scene.cup_spec(cup_name), scene.bottle_spec(bottle_name)
            if self.robot is None:
                geoms = "\n".join(scene.bottle_geoms_xml(bottle))
                body = f'<body name="bottle" pos="0.3 0 0.0005"><freejoint name="bottle"/>{geoms}</body>'
                hand = ('<body name="hand" mocap="true" pos="0.3 0 0.0005">'
                        f'<geom name="hand_visual" type="capsule" fromto="0 {bottle.body_outer_radius_m + 0.012:.4f} '
                        f'{bottle.grasp_height_m - 0.03:.4f} 0 {bottle.body_outer_radius_m + 0.012:.4f} '
                        f'{bottle.grasp_height_m + 0.03:.4f}" size="0.014" rgba="0.9 0.7 0.6 1" class="visual"/></body>')
                extra = ('<equality><weld name="grip" body1="hand" body2="bottle" relpose="0 0 0 1 0 0 0" '
                         'solref="0.01 1" solimp="0.95 0.99 0.001 0.5 2"/></equality>')
                xml = scene.scene_xml(cup, body, n_grains, self._camera_xml(), extra_worldbody=hand, extra=extra,
                                      offscreen=self._offscreen(), appearance=appearance)
            else:
                geoms = "\n".join(scene.bottle_geoms_xml(bottle))
                body = f'<body name="bottle" pos="0 0 0.2">{geoms}</body>'
                rx, act = robots.robot_mjcf(self.robot, body, bottle.body_outer_radius_m)
                exclude = ('<contact><exclude body1="bottle" body2="link7"/><exclude body1="bottle" body2="flange"/>'
                           '<exclude body1="world" body2="link1"/></contact>')
                xml = scene.scene_xml(cup, "", n_grains, self._camera_xml(), robot_xml=rx, extra=act + exclude,
                                      robot_defaults=robots.ROBOT_DEFAULTS, offscreen=self._offscreen(),
                                      appearance=appearance)
            m = mujoco.MjModel.from_xml_string(xml)
            self._models[key] = m
        self.model = self._models[key]
        self.data = mujoco.MjData(self.model)
        self._scratch = mujoco.MjData(self.model)
        self._key = key
        m = self.model
        self.cup_spec, self.bottle_spec = scene.cup_spec(cup_name), scene.bottle_spec(bottle_name)
        self.n_grains = n_grains
        self._grain_body = np.array([m.body(f"grain{i}").id for i in range(n_grains)])
        self._grain_qadr = np.array([m.jnt_qposadr[m.joint(f"grain{i}").id] for i in range(n_grains)])
        self._grain_vadr = np.array([m.jnt_dofadr[m.joint(f"grain{i}").id] for i in range(n_grains)])
        self._bottle_body = m.body("bottle").id
        self._cup_body = m.body("cup").id
        # segmentation: geom id -> label
        lab = np.zeros(m.ngeom, dtype=np.int32)
        for g in range(m.ngeom):
            b = m.geom_bodyid[g]
            name = m.body(b).name
            if name == "bottle":
                lab[g] = scene.LABELS["bottle"]
            elif name == "cup":
                lab[g] = scene.LABELS["cup"]
            elif name.startswith("grain"):
                lab[g] = scene.LABELS["grain"]
            elif name == "hand" and self.robot is None:
                lab[g] = scene.LABELS["hand"]
            elif b == 0:
                lab[g] = scene.LABELS["table"]
            else:
                lab[g] = scene.LABELS["robot"]
        self._geom_label = lab
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._render_renderer is not None:
            self._render_renderer.close()
            self._render_renderer = None
        for r in self._rgb_renderers.values():
            r.close()
        self._rgb_renderers = {}
        if self.robot is not None:
            self._osc = OperationalSpaceController(m, "tcp", 7, self.robot.torque_limits_nm)
            self._tcp_site = m.site("tcp").id
            self._limits = robots.limits_array(self.robot)
            self._check_pairs = self._self_collision_pairs()
        else:
            self._mocap = m.body_mocapid[m.body("hand").id]
            self._bottle_qadr = m.jnt_qposadr[m.joint("bottle").id]

    # ------------------------------------------------------------------ reset
    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        opts = dict(self.defaults)
        if options:
            # LeRobot's evaluator passes bookkeeping keys of its own (e.g. "lerobot_new_rollout")
            options = {k: v for k, v in options.items() if not str(k).startswith("lerobot_")}
            unknown = set(options) - set(opts)
            if unknown:
                raise PourEnvError(f"unknown reset option(s) {sorted(unknown)}; valid: {sorted(opts)}")
            opts.update(options)
        opts["n_grains"] = int(opts["n_grains"]) if isinstance(opts["n_grains"], (int, np.integer)) else opts["n_grains"]
        self._check_options(opts)
        self.options = opts
        self.configuration = scene.get_configuration(opts["configuration"])
        self._build(opts["cup"], opts["bottle"], opts["n_grains"], opts["appearance"])
        rng = self.np_random
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        jit = opts["position_jitter_m"]
        cup_xy = self.configuration.cup_xy_m + rng.uniform(-jit, jit, 2)
        bottle_xy = self.configuration.bottle_xy_m + rng.uniform(-jit, jit, 2)
        m.body_pos[self._cup_body] = [cup_xy[0], cup_xy[1], 0.0]
        self.T_world_cup = make_T(np.eye(3), [cup_xy[0], cup_xy[1], 0.0])
        lift = float(opts["start_lift_m"])
        if self.robot is None and lift > 0:
            raise PourEnvError("start_lift_m is for the robot envs; the human demonstrator always starts "
                               "with the bottle on the table (its pick phase lifts it)")
        T_world_bottle0 = make_T(np.eye(3), [bottle_xy[0], bottle_xy[1], 0.0005 + lift])
        self.T_world_bottle_start = T_world_bottle0
        self.step_count = 0
        self.time_s = 0.0
        self.infeasible = ""
        self.infeasible_step = -1
        self.collision = ""
        self.sim_fault = ""
        self._track_bad_s = 0.0
        self._obs_age = 0
        self._last_clouds = {}
        info = {}
        if self.robot is None:
            self.demo = plan_human_demo(T_world_bottle0[:3, 3], self.T_world_cup[:3, 3], self.bottle_spec,
                                        self.cup_spec, rng, dt_s=scene.TIMESTEP_S)
            d.qpos[self._bottle_qadr:self._bottle_qadr + 3] = T_world_bottle0[:3, 3]
            d.qpos[self._bottle_qadr + 3:self._bottle_qadr + 7] = [1, 0, 0, 0]
            d.mocap_pos[self._mocap] = T_world_bottle0[:3, 3]
            d.mocap_quat[self._mocap] = [1, 0, 0, 0]
            steps = lambda t: int(round(t * self.control_hz))
            self.phase_boundaries = {k: (steps(a), steps(b)) for k, (a, b) in self.demo.phase_times_s.items()}
            info["phase_boundaries"] = dict(self.phase_boundaries)
            info["demo_params"] = dict(self.demo.params)
        else:
            ok = self._reset_robot(T_world_bottle0)
            if not ok:
                self._set_infeasible("start_pose_unreachable")
        mujoco.mj_forward(m, d)
        # grains settle inside the held bottle
        T_wb = self._T_world_bottle()
        pts = scene.grain_start_positions_bottle(self.bottle_spec, self.n_grains, rng)
        pts_w = pts @ T_wb[:3, :3].T + T_wb[:3, 3]
        for i in range(self.n_grains):
            a = self._grain_qadr[i]
            d.qpos[a:a + 3] = pts_w[i]
            d.qpos[a + 3:a + 7] = [1, 0, 0, 0]
        mujoco.mj_forward(m, d)
        self.monitor = grading.FaultMonitor(self.cup_spec, self.bottle_spec, scene.TABLE_HALF_EXTENT_M,
                                            scene.TABLE_CENTER_XY_M, scene.FLOOR_Z_M)
        for k in range(int(SETTLE_S / scene.TIMESTEP_S)):
            self._physics_step(hold=True)
        d.time = 0.0
        self.T_world_bottle_first = self._T_world_bottle()  # the frame "relative" actions start from
        self._obs = self._observe(rng)
        info.update(self._info())
        info["configuration"] = self.configuration.name
        info["camera"] = self.camera_info()
        return _copy_obs(self._obs), info

    # ------------------------------------------------------------------ robot helpers
    def _grasp_tcp_in_bottle(self) -> np.ndarray:
        """T_bottle_tcp: the TCP on the bottle axis at its grasp height; approach direction
        (TCP z) horizontal: Franka from the side away from the cup (thesis 5.2), Kinova from
        behind (from the robot base, +x)."""
        if self.robot.grasp == "side":
            approach = np.array([0.0, -1.0, 0.0]) if self.configuration.grasp_side == "left" else np.array([0.0, 1.0, 0.0])
        else:
            approach = np.array([1.0, 0.0, 0.0])
        # the hand's x axis points down the bottle for a left grasp and up for a right grasp
        # (mirror images: the Panda's asymmetric wrist (joint 7) keeps room for the pour)
        roll = self.grasp_roll_sign * (1.0 if self.robot.grasp != "side" or self.configuration.grasp_side == "left" else -1.0)
        x_axis = np.array([0.0, 0.0, -1.0]) * roll
        y_axis = np.cross(approach, x_axis)
        R = np.stack([x_axis, y_axis, approach], axis=1)
        return make_T(R, [0.0, 0.0, self.bottle_spec.grasp_height_m])

    def _reset_robot(self, T_world_bottle0) -> bool:
        m, d = self.model, self.data
        self.T_bottle_tcp = self._grasp_tcp_in_bottle()
        T_tcp_bottle = inv_T(self.T_bottle_tcp)
        # bottle as a child body of the hand: hand -> tcp -> bottle
        T_hand_tcp = make_T(np.eye(3), [0, 0, self.robot.tcp_offset_m])
        T_hand_bottle = T_hand_tcp @ T_tcp_bottle
        m.body_pos[self._bottle_body] = T_hand_bottle[:3, 3]
        m.body_quat[self._bottle_body] = mat_to_quat(T_hand_bottle[:3, :3])
        T_world_tcp = T_world_bottle0 @ self.T_bottle_tcp
        best = None
        seeds = [np.array(self.robot.home_rad)]
        rng = np.random.default_rng(12345)
        lim = np.where(np.isfinite(self._limits), self._limits, np.array([-math.pi, math.pi]))
        seeds += [rng.uniform(lim[:, 0], lim[:, 1]) for _ in range(40)]
        for s in seeds:
            q, ok, pe, re = robots.solve_ik(m, self._scratch, self._tcp_site, 7, T_world_tcp[:3, 3],
                                            T_world_tcp[:3, :3], s, self._limits, iters=200)
            if ok:
                # prefer joint-limit margin (up to 0.6 rad) and a high elbow (away from the table)
                self._scratch.qpos[:7] = q
                mujoco.mj_kinematics(m, self._scratch)
                elbow_z = self._scratch.xpos[m.body("link4").id][2]
                score = min(self._limit_margin(q), self.posture_margin_cap) + self.posture_elbow_weight * elbow_z
                if best is None or score > best[1]:
                    best = (q, score)
        if best is None:
            d.qpos[:7] = self.robot.home_rad
            self.q_posture = np.array(self.robot.home_rad)
            mujoco.mj_forward(m, d)
            T = self._T_world_tcp()
            self._interp = SegmentInterpolator(T[:3, 3], T[:3, :3])
            self._ik_q = d.qpos[:7].copy()
            return False
        d.qpos[:7] = best[0]
        self.q_posture = best[0].copy()
        self._ik_q = best[0].copy()
        mujoco.mj_forward(m, d)
        self._interp = SegmentInterpolator(T_world_tcp[:3, 3], T_world_tcp[:3, :3])
        return True

    def _limit_margin(self, q) -> float:
        lo, hi = self._limits[:, 0], self._limits[:, 1]
        fin = np.isfinite(lo)
        if not fin.any():
            return 10.0
        return float(np.min(np.minimum(q[fin] - lo[fin], hi[fin] - q[fin])))

    def _self_collision_pairs(self):
        """Geom pairs to check for self-collision: arm links >= 3 apart in the chain, and
        the bottle against links 1-4."""
        m = self.model
        link_of = {}
        for g in range(m.ngeom):
            name = m.body(m.geom_bodyid[g]).name
            if name.startswith("link"):
                link_of[g] = int(name[4:])
            elif name in ("flange", "hand"):
                link_of[g] = 8
        pairs = []
        gs = sorted(link_of)
        for i, a in enumerate(gs):
            for b in gs[i + 1:]:
                if abs(link_of[a] - link_of[b]) >= 3 and min(link_of[a], link_of[b]) >= 1:
                    pairs.append((a, b))
        # capsules that overlap already at the home posture are structural, not collisions
        self._scratch.qpos[:7] = self.robot.home_rad
        mujoco.mj_kinematics(m, self._scratch)
        fromto = np.zeros(6)
        pairs = [(a, b) for a, b in pairs if mujoco.mj_geomDistance(m, self._scratch, a, b, 0.05, fromto) > 0.005]
        bottle_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == self._bottle_body]
        probe = bottle_geoms[1::6]
        for g in probe:
            for a in gs:
                if link_of[a] <= 4:
                    pairs.append((g, a))
        return pairs

    def _self_collision(self, data) -> str:
        fromto = np.zeros(6)
        for a, b in self._check_pairs:
            dist = mujoco.mj_geomDistance(self.model, data, a, b, 0.02, fromto)
            if dist < -0.01:
                return f"self_collision:{self.model.geom(a).name}/{self.model.geom(b).name}"
        return ""

    def _set_infeasible(self, reason: str):
        if not self.infeasible:
            self.infeasible = reason
            self.infeasible_step = self.step_count

    def _check_feasible(self, T_world_tcp):
        """IK for the commanded TCP target (warm-started along the trajectory), joint limits,
        reach and self-collision; reasons are reported in info["infeasible"], never acted on."""
        spec = self.robot
        p, R = T_world_tcp[:3, 3], T_world_tcp[:3, :3]
        if np.linalg.norm(p - robots.shoulder_position_m(spec)) > robots.reach_radius_m(spec):
            return "reach"
        q, ok, pe, re = robots.solve_ik(self.model, self._scratch, self._tcp_site, 7, p, R,
                                        self.data.qpos[:7].copy(), self._limits, iters=60,
                                        tol_pos_m=2e-3, tol_rot_rad=0.02)
        if not ok:
            q2, ok2, pe2, re2 = robots.solve_ik(self.model, self._scratch, self._tcp_site, 7, p, R, self._ik_q,
                                                self._limits, iters=60, tol_pos_m=2e-3, tol_rot_rad=0.02)
            if ok2:
                q, ok = q2, True
        if not ok:
            lo, hi = self._limits[:, 0], self._limits[:, 1]
            at = np.nonzero((q - lo < 1e-3) | (hi - q < 1e-3))[0]
            return f"joint_limit:joint{at[0] + 1}" if at.size else "ik_no_solution"
        self._ik_q = q
        self._scratch.qpos[:7] = q
        mujoco.mj_kinematics(self.model, self._scratch)
        return self._self_collision(self._scratch)

    def _confirm_infeasible(self, reason: str):
        """A failed IK / self-collision prediction counts once the arm itself shows it: the
        control period ends with the TCP off its target (> 5 mm or > 3 deg) or a joint within
        1 deg of its limit (a predicted self-collision counts at once)."""
        if reason.startswith("self_collision") or reason == "reach":
            self._set_infeasible(reason)
            return
        p_ref, R_ref = self._interp.p_new, self._interp.R_new
        T = self._T_world_tcp()
        off = (np.linalg.norm(T[:3, 3] - p_ref) > 0.005
               or rotation_angle_between(T[:3, :3], R_ref) > math.radians(3))
        q = self.data.qpos[:7]
        lo, hi = self._limits[:, 0], self._limits[:, 1]
        at = np.nonzero((q - lo < math.radians(1)) | (hi - q < math.radians(1)))[0]
        if at.size:
            self._set_infeasible(f"joint_limit:joint{at[0] + 1}")
        elif off:
            self._set_infeasible(reason)

    def _T_world_tcp(self):
        d = self.data
        return make_T(d.site_xmat[self._tcp_site].reshape(3, 3), d.site_xpos[self._tcp_site])

    def info_T_world_bottle(self) -> np.ndarray:
        """4x4 pose of the bottle frame (base centre) in the world frame."""
        return self._T_world_bottle()

    def _T_world_bottle(self):
        d = self.data
        return make_T(d.xmat[self._bottle_body].reshape(3, 3), d.xpos[self._bottle_body])

    # ------------------------------------------------------------------ stepping
    def _physics_step(self, hold=False):
        m, d = self.model, self.data
        if self.robot is None:
            if not hold:
                p, q = self.demo.pose_at(self.time_s)
                d.mocap_pos[self._mocap] = p
                d.mocap_quat[self._mocap] = q
            mujoco.mj_step(m, d)
        else:
            mujoco.mj_step1(m, d)
            if hold:
                z = np.zeros(3)
                p, v, a, R, w, al = self._interp.p_new, z, z, self._interp.R_new, z, z
            else:
                p, v, a, R, w, al = self._interp.at(self._t_in_seg)
            d.ctrl[:7] = self._osc.torque(d, p, R, v, w, self.q_posture, a, al)
            mujoco.mj_step2(m, d)
            self._last_ref = (p, R)
        if not hold:
            self.time_s += scene.TIMESTEP_S
            self._t_in_seg += scene.TIMESTEP_S

    def _validate_action(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (7,):
            raise PourEnvError(f"action must have shape (7,) = x, y, z (m, world) + quaternion w, x, y, z; "
                               f"got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise PourEnvError(f"action must be finite; got {a.tolist()}")
        n = np.linalg.norm(a[3:])
        if n < 1e-3 or (self.strict_quaternion and abs(n - 1.0) > 1e-3):
            raise PourEnvError(f"action quaternion (w, x, y, z) {a[3:].tolist()} has norm {n:.4g}; "
                               f"it must be a unit quaternion" + ("" if self.strict_quaternion else
                                                                  " (norm >= 1e-3 is normalised)"))
        quat = a[3:] / n
        pos = a[:3]
        if self.action_frame == "relative":
            T = make_T(quat_to_mat(quat), pos) @ self.T_world_bottle_first
            pos, quat = T[:3, 3], mat_to_quat(T[:3, :3])
        clipped = np.clip(pos, WORKSPACE_LOW_M, WORKSPACE_HIGH_M)
        return clipped, quat, bool(np.any(clipped != pos))

    def step(self, action):
        if self._obs is None:
            raise PourEnvError("call reset() before step()")
        pos, quat, clipped = self._validate_action(action)
        if self.robot is not None:
            if clipped:
                self._set_infeasible("out_of_workspace")
            T_target = make_T(quat_to_mat(quat), pos) @ self.T_bottle_tcp
            pending = self._check_feasible(T_target)
            self._interp.set_target(T_target[:3, 3], T_target[:3, :3], 1.0 / self.control_hz, self.n_substeps)
        self._t_in_seg = 0.0
        finite = True
        for k in range(self.n_substeps):
            self._physics_step()
            if k % 2 == 1:
                gp = self.data.xpos[self._grain_body]
                finite = bool(np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel)))
                fault = self.monitor.check(gp, self.T_world_cup, self._T_world_bottle(), finite)
                if fault:
                    self.sim_fault = fault
                    break
        if self.robot is not None and not self.sim_fault:
            self._track_and_collide()
            if pending:
                self._confirm_infeasible(pending)
        self.step_count += 1
        terminated = bool(self.sim_fault)
        if self.robot is None and self.time_s >= self.demo.duration_s:
            terminated = True
        if not self.sim_fault:
            if self.obs_every and self.step_count % self.obs_every == 0:
                self._obs = self._observe(self.np_random)
                self._obs_age = 0
            else:
                self._obs_age += 1
        info = self._info()
        obs = _copy_obs(self._obs)
        return obs, 1.0 if info["is_success"] else 0.0, terminated, False, info

    def _track_and_collide(self):
        d = self.data
        p_ref, R_ref = self._last_ref
        T = self._T_world_tcp()
        e_p = np.linalg.norm(T[:3, 3] - p_ref)
        e_r = rotation_angle_between(T[:3, :3], R_ref)
        if e_p > 0.02 or e_r > math.radians(10):
            self._track_bad_s += 1.0 / self.control_hz
            if self._track_bad_s >= 0.3:
                q = d.qpos[:7]
                lo, hi = self._limits[:, 0], self._limits[:, 1]
                at = np.nonzero((q - lo < math.radians(1)) | (hi - q < math.radians(1)))[0]
                self._set_infeasible(f"joint_limit:joint{at[0] + 1}" if at.size else "tracking")
        else:
            self._track_bad_s = 0.0
        # an arm joint pushing against its limit (the real arm would stop there)
        lim_f = np.abs(d.qfrc_constraint[:7]) > 0.05
        q = d.qpos[:7]
        near = (q - self._limits[:, 0] < math.radians(0.5)) | (self._limits[:, 1] - q < math.radians(0.5))
        if np.any(lim_f & near):
            self._set_infeasible(f"joint_limit:joint{int(np.argmax(lim_f & near)) + 1}")
        if not self.collision:  # first contact of the arm with table/cup, or bottle with cup
            for i in range(d.ncon):
                c = d.contact[i]
                lab1, lab2 = self._geom_label[c.geom1], self._geom_label[c.geom2]
                robot_hit = (lab1 == scene.LABELS["robot"] and lab2 in (scene.LABELS["table"], scene.LABELS["cup"])) or \
                            (lab2 == scene.LABELS["robot"] and lab1 in (scene.LABELS["table"], scene.LABELS["cup"]))
                bottle_hit = ({lab1, lab2} == {scene.LABELS["bottle"], scene.LABELS["cup"]})
                if robot_hit or bottle_hit:
                    self.collision = f"{self.model.geom(c.geom1).name}/{self.model.geom(c.geom2).name}"
                    break

    # ------------------------------------------------------------------ observation / info
    def _render_views(self, renderer):
        renderer.update_scene(self.data, camera=self.camera.name)
        rgb = renderer.render().copy()
        renderer.enable_depth_rendering()
        depth = renderer.render().copy()
        renderer.disable_depth_rendering()
        renderer.enable_segmentation_rendering()
        seg = renderer.render().copy()
        renderer.disable_segmentation_rendering()
        labels = np.zeros(seg.shape[:2], dtype=np.int32)
        is_geom = (seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)) & (seg[..., 0] >= 0)
        labels[is_geom] = self._geom_label[seg[..., 0][is_geom]]
        return rgb, depth, labels

    def render_views(self):
        """(rgb uint8 (H, W, 3), depth float (H, W) m, labels int (H, W)) from the camera;
        labels follow scene.LABELS."""
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, self.camera.height, self.camera.width)
        return self._render_views(self._renderer)

    def _observe(self, rng):
        rgb, depth, labels = self.render_views()
        depth_n = noisy_depth(depth, rng, self.options["depth_noise_std"], self.options["depth_dropout"])
        K, T = self.camera.K, self.camera.T_world_cam
        obs = {}
        self._visible = {}
        for name in ("bottle", "cup"):
            pts, count = object_points(depth_n, labels, scene.LABELS[name], self.n_particles, K, T, rng)
            self._visible[name] = count
            if pts is None:  # fully occluded: keep the last cloud (or the object's position)
                pts = self._last_clouds.get(name)
                if pts is None:
                    T_obj = self._T_world_bottle() if name == "bottle" else self.T_world_cup
                    pts = np.repeat(T_obj[None, :3, 3], self.n_particles, 0)
            self._last_clouds[name] = pts
            obs[f"particles.{name}"] = np.clip(pts, POINTS_LOW_M, POINTS_HIGH_M).astype(np.float32)
        obs["pixels"] = rgb
        if self.pixels_cameras:
            self._obs = obs  # render_rgb needs an observed state
            size = (self.camera.height, self.camera.width)
            obs["pixels"] = {c: rgb if c == self.camera.name else self.render_rgb(c, size) for c in self.pixels_cameras}
        obs["agent_pos"] = self._agent_pos()
        self._depth, self._labels = depth, labels
        return obs

    def _agent_pos(self):
        d = self.data
        if self.robot is None:
            p, qt = d.mocap_pos[self._mocap], d.mocap_quat[self._mocap]
            q = np.zeros(7)
        else:
            p = d.site_xpos[self._tcp_site]
            qt = mat_to_quat(d.site_xmat[self._tcp_site].reshape(3, 3))
            q = d.qpos[:7].copy()
            cont = ~np.isfinite(self._limits[:, 0])
            q[cont] = (q[cont] + math.pi) % (2 * math.pi) - math.pi
        return np.clip(np.concatenate([p, qt, q]), -2 * math.pi, 2 * math.pi).astype(np.float32)

    def grain_positions(self) -> np.ndarray:
        """(n_grains, 3) grain centres, world frame (m)."""
        return self.data.xpos[self._grain_body].copy()

    def set_grain_positions(self, points_world, reset_fault_monitor: bool = True):
        """Teleport the grains (tests, scripted checks); velocities are zeroed. With
        reset_fault_monitor=False the teleport is seen by the fault monitor (a grain moved
        from inside a container to outside its wall is a fault)."""
        pts = np.asarray(points_world, dtype=float)
        if pts.shape != (self.n_grains, 3):
            raise PourEnvError(f"grain positions must have shape ({self.n_grains}, 3), got {pts.shape}")
        for i in range(self.n_grains):
            a, v = self._grain_qadr[i], self._grain_vadr[i]
            self.data.qpos[a:a + 3] = pts[i]
            self.data.qpos[a + 3:a + 7] = [1, 0, 0, 0]
            self.data.qvel[v:v + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)
        if reset_fault_monitor:
            self.monitor.reset()

    def grade(self) -> dict:
        """Current grain counts and outcome (see grading.py)."""
        gp = self.grain_positions()
        vel = np.stack([self.data.qvel[v:v + 3] for v in self._grain_vadr])
        counts = grading.count_grains(gp, self.T_world_cup, self.cup_spec, self._T_world_bottle(),
                                      self.bottle_spec, velocities=vel)
        return counts

    def _info(self):
        T_wb = self._T_world_bottle()
        info = {"T_world_bottle": T_wb, "T_world_cup": self.T_world_cup.copy(), "time_s": self.time_s,
                "sim_fault": self.sim_fault, "obs_age": self._obs_age,
                "particles_visible_px": dict(self._visible) if hasattr(self, "_visible") else {}}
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
        if self.robot is None:
            info["phase"] = self.demo.phase_at(max(self.time_s - 1e-9, 0.0))
            info["T_world_hand"] = make_T(quat_to_mat(self.data.mocap_quat[self._mocap]), self.data.mocap_pos[self._mocap])
        else:
            info["infeasible"] = self.infeasible
            info["infeasible_step"] = self.infeasible_step
            info["feasible"] = not self.infeasible
            info["collision"] = self.collision
            info["T_world_tcp"] = self._T_world_tcp()
            info["q"] = self.data.qpos[:7].copy()
        return info

    def camera_info(self) -> dict:
        """K (3x3, pixels), distortion (5,), T_world_cam (4x4, OpenCV camera frame), width, height."""
        return self.camera.info()

    def bottle_pose(self) -> np.ndarray:
        """Current bottle pose as an action-format 7-vector (x, y, z, qw, qx, qy, qz)."""
        T = self._T_world_bottle()
        return np.concatenate([T[:3, 3], mat_to_quat(T[:3, :3])]).astype(np.float32)

    def render_rgb(self, camera_name: str, size=None) -> np.ndarray:
        """RGB uint8 (H, W, 3) of the current state from a named camera ("front" or one of
        extra_cameras); size = (H, W) pixels, default that camera's own size. Call after reset()."""
        cams = {c.name: c for c in [self.camera] + self.extra_cameras}
        if camera_name not in cams:
            raise PourEnvError(f"unknown camera {camera_name!r}; this env has {sorted(cams)} "
                               f"(add fixed ones with extra_cameras=)")
        if self._obs is None:
            raise PourEnvError("call reset() before render_rgb()")
        h, w = (cams[camera_name].height, cams[camera_name].width) if size is None else (int(size[0]), int(size[1]))
        ow, oh = self._offscreen()
        if not (1 <= h <= oh and 1 <= w <= ow):
            raise PourEnvError(f"render_rgb size {(h, w)} must be within the offscreen buffer (H, W) = {(oh, ow)}; "
                               f"raise render_size or the camera's size")
        r = self._rgb_renderers.get((h, w))
        if r is None:
            r = self._rgb_renderers[(h, w)] = mujoco.Renderer(self.model, h, w)
        r.update_scene(self.data, camera=camera_name)
        return r.render().copy()

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._render_renderer is None:
            self._render_renderer = mujoco.Renderer(self.model, self.render_size[0], self.render_size[1])
        self._render_renderer.update_scene(self.data, camera=self.camera.name)
        return self._render_renderer.render().copy()

    def close(self):
        for r in (self._renderer, self._render_renderer, *self._rgb_renderers.values()):
            if r is not None:
                r.close()
        self._renderer = self._render_renderer = None
        self._rgb_renderers = {}
