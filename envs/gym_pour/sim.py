"""The scene/physics core of a PourEnv: the MuJoCo model (built once per scene variant and
cached) and data, the bodies and grains, segmentation labels, rendering and the perceived
point clouds of bottle and cup. World frame, metres; see scene.py.
"""

from __future__ import annotations

import mujoco
import numpy as np

from . import scene
from .cameras import Camera, CameraRig
from .errors import PourEnvError
from .obstacles import obstacle_body_xml
from .perception import noisy_depth, object_points, scene_points
from .perturbations import CUP_SLIDE_ARMATURE_KG
from .spaces import POINTS_HIGH_M, POINTS_LOW_M
from .transforms import make_T, mat_to_quat

# the constraint solver's iteration cap: 50 up to DEFAULT_N_GRAINS grains, growing with the grains above
# (a full bottle, 189: 158). With 50, a full bottle turned back left CG unconverged at its cap in most
# steps and pushed grains through the bottle's wall (docs/gym_pour.md, "The amount asked")
SOLVER_ITERATIONS = 50


def solver_iterations(n_grains: int) -> int:
    """The solver's iteration cap for a scene with ``n_grains`` grains (SOLVER_ITERATIONS per
    DEFAULT_N_GRAINS grains, never fewer than SOLVER_ITERATIONS)."""
    return max(SOLVER_ITERATIONS, round(SOLVER_ITERATIONS * n_grains / scene.DEFAULT_N_GRAINS))


class Simulation:
    """Model, data and renderers of one env; `build()` switches the scene variant."""

    def __init__(self, cameras: CameraRig):
        self.cameras = cameras
        self._models = {}
        self._key = None
        self._renderer = None  # the observation camera: rgb, depth, segmentation
        self._render_renderer = None  # render()
        self._rgb_renderers = {}  # render_rgb() by (H, W)
        self.last_clouds = {}  # object -> its last perceived cloud (an occluded object keeps it)
        self.visible = {}  # object -> visible pixel count at the last observation

    # ------------------------------------------------------------------ model
    def build(self, driver, cup_name: str, bottle_name: str, n_grains: int, appearance: str,
              movable_cup: bool = False, obstacle: str | None = None) -> bool:
        """Make the scene variant current (new MjData); False if it already was. movable_cup: the
        cup on two slide joints (perturbations.py: cup_shift), else static. obstacle: a kind of
        obstacles.OBSTACLES on the table (posed by place_obstacle), None: none."""
        key = ((cup_name, bottle_name, n_grains, appearance) + (("movable_cup",) if movable_cup else ())
               + ((obstacle,) if obstacle else ()))
        if key == self._key:
            return False
        if key not in self._models:
            cup, bottle = scene.cup_spec(cup_name), scene.bottle_spec(bottle_name)
            parts = driver.scene_parts(bottle)
            if obstacle:
                parts["extra_worldbody"] = parts.get("extra_worldbody", "") + obstacle_body_xml(obstacle)
            xml = scene.scene_xml(cup, n_grains=n_grains, camera_xml=self.cameras.mjcf(),
                                  offscreen=self.cameras.offscreen(), appearance=appearance,
                                  cup_slide_armature_kg=CUP_SLIDE_ARMATURE_KG if movable_cup else None,
                                  bottle=bottle, iterations=solver_iterations(n_grains), **parts)
            self._models[key] = mujoco.MjModel.from_xml_string(xml, scene.scene_assets(cup, bottle, appearance))
        m = self.model = self._models[key]
        self.data = mujoco.MjData(m)
        self.scratch = mujoco.MjData(m)  # kinematics for IK and collision checks, off the simulated state
        self._key = key
        self.cup_spec, self.bottle_spec = scene.cup_spec(cup_name), scene.bottle_spec(bottle_name)
        self.n_grains = n_grains
        self.grain_body = np.array([m.body(f"grain{i}").id for i in range(n_grains)])
        self.grain_qadr = np.array([m.jnt_qposadr[m.joint(f"grain{i}").id] for i in range(n_grains)])
        self.grain_vadr = np.array([m.jnt_dofadr[m.joint(f"grain{i}").id] for i in range(n_grains)])
        self.bottle_body = m.body("bottle").id
        self.cup_body = m.body("cup").id
        cup_joints = [m.joint(f"cup_{ax}").id for ax in "xy"] if movable_cup else []
        self.cup_qadr = np.array([m.jnt_qposadr[j] for j in cup_joints], dtype=int)  # empty: static cup
        self.cup_vadr = np.array([m.jnt_dofadr[j] for j in cup_joints], dtype=int)
        self.geom_label = self._geom_labels(driver.hand_label)
        self.obstacle_kind, self.obstacle = obstacle, None  # its pose: place_obstacle
        self.obstacle_geom = m.geom("obstacle_geom").id if obstacle else -1
        # what may not touch it: the bottle, the arm and the hand
        self.agent_geoms = np.isin(self.geom_label, [scene.LABELS[k] for k in ("bottle", "robot", "hand")])
        self.close()
        return True

    def _geom_labels(self, hand_label: int) -> np.ndarray:
        """Segmentation label (scene.LABELS) of every geom id."""
        m = self.model
        lab = np.zeros(m.ngeom, dtype=np.int32)
        for g in range(m.ngeom):
            b = m.geom_bodyid[g]
            name = m.body(b).name
            if name in ("bottle", "cup"):
                lab[g] = scene.LABELS[name]
            elif name.startswith("grain"):
                lab[g] = scene.LABELS["grain"]
            elif name == "hand":
                lab[g] = hand_label
            elif name == "obstacle":
                lab[g] = scene.LABELS["obstacle"]
            elif b == 0:
                lab[g] = scene.LABELS["table"]
            else:
                lab[g] = scene.LABELS["robot"]
        return lab

    # ------------------------------------------------------------------ state
    def reset_episode(self):
        """MuJoCo's reset of the data (model defaults, time 0); the perceived clouds are forgotten."""
        mujoco.mj_resetData(self.model, self.data)
        self.last_clouds = {}

    def place_cup(self, xy_m):
        """Stand the cup at xy_m (m) on the table; sets T_world_cup."""
        self.model.body_pos[self.cup_body] = [xy_m[0], xy_m[1], 0.0]
        self.T_world_cup = make_T(np.eye(3), [xy_m[0], xy_m[1], 0.0])

    def place_obstacle(self, pose) -> None:
        """Pose the obstacle body (obstacles.ObstaclePose); kept as ``self.obstacle``."""
        b = self.model.body("obstacle").id
        self.model.body_pos[b] = pose.centre_m
        self.model.body_quat[b] = mat_to_quat(pose.to_world()[:3, :3])
        self.obstacle = pose

    def obstacle_touched(self) -> bool:
        """Whether the bottle, the arm or the hand touches the obstacle now (MuJoCo's contacts)."""
        if self.obstacle_geom < 0 or self.data.ncon == 0:
            return False
        pairs = self.data.contact.geom[:self.data.ncon]
        other = np.where(pairs[:, 0] == self.obstacle_geom, pairs[:, 1],
                         np.where(pairs[:, 1] == self.obstacle_geom, pairs[:, 0], -1))
        other = other[other >= 0]
        return bool(other.size and self.agent_geoms[other].any())

    def T_world_bottle(self) -> np.ndarray:
        """4x4 pose of the bottle frame (base centre) in the world frame."""
        d = self.data
        return make_T(d.xmat[self.bottle_body].reshape(3, 3), d.xpos[self.bottle_body])

    def grain_positions(self) -> np.ndarray:
        """(n_grains, 3) grain centres, world frame (m)."""
        return self.data.xpos[self.grain_body].copy()

    def grain_velocities(self) -> np.ndarray:
        """(n_grains, 3) linear grain velocities (m/s)."""
        return np.stack([self.data.qvel[v:v + 3] for v in self.grain_vadr])

    def place_grains(self, points_world):
        """Teleport the grains to points_world (n_grains, 3) m, upright and at rest."""
        pts = np.asarray(points_world, dtype=float)
        if pts.shape != (self.n_grains, 3):
            raise PourEnvError(f"grain positions must have shape ({self.n_grains}, 3), got {pts.shape}")
        for i in range(self.n_grains):
            a, v = self.grain_qadr[i], self.grain_vadr[i]
            self.data.qpos[a:a + 3] = pts[i]
            self.data.qpos[a + 3:a + 7] = [1, 0, 0, 0]
            self.data.qvel[v:v + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)

    # ------------------------------------------------------------------ rendering / perception
    def render_views(self, segmentation: bool = True):
        """(rgb uint8 (H, W, 3), depth float (H, W) m, labels int (H, W)) from the observation
        camera; labels follow scene.LABELS (None with ``segmentation=False``: one render less)."""
        cam = self.cameras.main
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, cam.height, cam.width)
        r = self._renderer
        r.update_scene(self.data, camera=cam.name)
        rgb = r.render().copy()
        r.enable_depth_rendering()
        depth = r.render().copy()
        r.disable_depth_rendering()
        if not segmentation:
            return rgb, depth, None
        r.enable_segmentation_rendering()
        seg = r.render().copy()
        r.disable_segmentation_rendering()
        labels = np.zeros(seg.shape[:2], dtype=np.int32)
        is_geom = (seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)) & (seg[..., 0] >= 0)
        labels[is_geom] = self.geom_label[seg[..., 0][is_geom]]
        return rgb, depth, labels

    def observe_clouds(self, rng, n_particles: int, depth_noise_std: float, depth_dropout: float,
                       scene_cloud_points: int = 0):
        """Perceived clouds: {"particles.bottle", "particles.cup": (n_particles, 3) float32 m} and
        the camera's RGB image. An occluded object keeps its last cloud (or, at the first
        observation, n_particles copies of its frame origin). With ``scene_cloud_points``, also
        "scene_points" (that many, 3) float32 m and "scene_points_count" (1,): the depth points not
        on the bottle, the cup, the grains or the robot, over the table (perception.scene_points)."""
        rgb, depth, labels = self.render_views()
        depth_n = noisy_depth(depth, rng, depth_noise_std, depth_dropout)
        K, T = self.cameras.main.K, self.cameras.main.T_world_cam
        clouds = {}
        self.visible = {}
        for name in ("bottle", "cup"):
            pts, count = object_points(depth_n, labels, scene.LABELS[name], n_particles, K, T, rng)
            self.visible[name] = count
            if pts is None:
                pts = self.last_clouds.get(name)
                if pts is None:
                    T_obj = self.T_world_bottle() if name == "bottle" else self.T_world_cup
                    pts = np.repeat(T_obj[None, :3, 3], n_particles, 0)
            self.last_clouds[name] = pts
            clouds[f"particles.{name}"] = np.clip(pts, POINTS_LOW_M, POINTS_HIGH_M).astype(np.float32)
        if scene_cloud_points:
            objects = [scene.LABELS[k] for k in ("bottle", "cup", "grain", "robot", "hand")]
            pts, count = scene_points(depth_n, labels, objects, scene_cloud_points, K, T, rng, scene.TABLE_CENTER_XY_M,
                                      scene.TABLE_HALF_EXTENT_M)
            clouds["scene_points"] = np.clip(pts, POINTS_LOW_M, POINTS_HIGH_M)
            clouds["scene_points_count"] = np.array([count], dtype=np.float32)
        return clouds, rgb

    def render_rgb(self, cam: Camera, size=None) -> np.ndarray:
        """RGB uint8 (H, W, 3) from cam; size = (H, W) pixels, default the camera's own."""
        h, w = (cam.height, cam.width) if size is None else (int(size[0]), int(size[1]))
        ow, oh = self.cameras.offscreen()
        if not (1 <= h <= oh and 1 <= w <= ow):
            raise PourEnvError(f"render_rgb size {(h, w)} must be within the offscreen buffer (H, W) = {(oh, ow)}; "
                               f"raise render_size or the camera's size")
        r = self._rgb_renderers.get((h, w))
        if r is None:
            r = self._rgb_renderers[(h, w)] = mujoco.Renderer(self.model, h, w)
        r.update_scene(self.data, camera=cam.name)
        return r.render().copy()

    def aim_camera(self, cam: Camera) -> None:
        """Move the scene's camera named ``cam.name`` to ``cam``'s pose (MuJoCo looks along -z, y up)."""
        i = self.model.camera(cam.name).id
        R = cam.T_world_cam[:3, :3] @ np.diag([1.0, -1.0, -1.0])
        self.model.cam_pos[i] = cam.position_m
        self.model.cam_quat[i] = mat_to_quat(R)
        self.cameras.replace(cam)

    def render_depth(self, cam: Camera) -> np.ndarray:
        """Depth float (H, W) metres along the optical axis from cam, at its own size."""
        key = ("depth", cam.height, cam.width)
        r = self._rgb_renderers.get(key)
        if r is None:
            r = self._rgb_renderers[key] = mujoco.Renderer(self.model, cam.height, cam.width)
            r.enable_depth_rendering()
        r.update_scene(self.data, camera=cam.name)
        return r.render().copy()

    def render_frame(self) -> np.ndarray:
        """RGB uint8 at the rig's render_size from the observation camera (env.render())."""
        if self._render_renderer is None:
            self._render_renderer = mujoco.Renderer(self.model, *self.cameras.render_size)
        self._render_renderer.update_scene(self.data, camera=self.cameras.main.name)
        return self._render_renderer.render().copy()

    def close(self):
        """Release the renderers (they are made again on demand)."""
        for r in (self._renderer, self._render_renderer, *self._rgb_renderers.values()):
            if r is not None:
                r.close()
        self._renderer = self._render_renderer = None
        self._rgb_renderers = {}
