"""Camera definitions: the pinhole `Camera`, the fixed extra cameras an env can add, and the
`CameraRig` of one env (the observation camera plus its extra RGB cameras).

Conventions: pixel (u, v) = (column, row) with integer coordinates at pixel centres
(OpenCV); camera frame x right, y down, z forward (OpenCV). `T_world_cam` maps camera-frame
points to the world frame (m).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .errors import PourEnvError
from .transforms import look_at_T


@dataclasses.dataclass
class Camera:
    """Pinhole camera with square pixels. Default: in front of the table, above it, looking
    back at the grid and the robot (the thesis' Azure Kinect stands opposite the robot, so
    objects in the same grid column would occlude each other)."""

    width: int = 160
    height: int = 120
    fovy_rad: float = math.radians(45.0)
    position_m: tuple = (1.30, 0.0, 0.62)
    look_at_m: tuple = (0.42, 0.0, 0.05)
    name: str = "front"

    @property
    def K(self) -> np.ndarray:
        """3x3 intrinsics (pixels)."""
        f = (self.height / 2.0) / math.tan(self.fovy_rad / 2.0)
        return np.array([[f, 0.0, (self.width - 1) / 2.0], [0.0, f, (self.height - 1) / 2.0], [0.0, 0.0, 1.0]])

    @property
    def distortion(self) -> np.ndarray:
        """OpenCV (k1, k2, p1, p2, k3): a simulated lens has none."""
        return np.zeros(5)

    @property
    def T_world_cam(self) -> np.ndarray:
        """4x4 pose of the OpenCV camera frame in the world frame."""
        return look_at_T(self.position_m, self.look_at_m)

    def mjcf(self) -> str:
        """MJCF <camera>: MuJoCo cameras look along -z with y up, so x_mj = x_cv, y_mj = -y_cv."""
        R = self.T_world_cam[:3, :3]
        xa, ya = R[:, 0], -R[:, 1]
        p = self.position_m
        return (f'<camera name="{self.name}" pos="{p[0]:.6g} {p[1]:.6g} {p[2]:.6g}" '
                f'xyaxes="{" ".join(f"{v:.6g}" for v in np.concatenate([xa, ya]))}" '
                f'fovy="{math.degrees(self.fovy_rad):.6g}"/>')

    def info(self) -> dict:
        return {"K": self.K, "distortion": self.distortion, "T_world_cam": self.T_world_cam,
                "width": self.width, "height": self.height}


# Fixed extra RGB cameras an env can add (PourEnv(extra_cameras=("side",))); they never feed
# the particle observation. "side": on the robot's right (-y), looking across the grid. "above": the
# camera whose depth frames show what has reached the cup (PourEnv(cup_depth=True)), aimed into the cup
# at each reset (above_cup), about 1.7 mm a pixel on the cup's floor.
EXTRA_CAMERAS: dict[str, Camera] = {
    "side": Camera(width=96, height=96, fovy_rad=math.radians(50.0), position_m=(0.55, -1.05, 0.55),
                   look_at_m=(0.40, 0.0, 0.08), name="side"),
    "above": Camera(width=160, height=120, fovy_rad=math.radians(12.0), position_m=(0.43, 0.0, 1.0),
                    look_at_m=(0.42, 0.0, 0.0), name="above"),
}
#: the camera whose depth frames PourEnv(cup_depth=True) observes, aimed at each reset (above_cup):
#: CUP_CAMERA_HEIGHT_M over the table and CUP_CAMERA_BACK_M past the cup on the side away from the
#: bottle, looking down into the cup (the bottle tilted over the cup, and the hand holding it, hide
#: the cup from straight above while it pours)
CUP_DEPTH_CAMERA = "above"
CUP_CAMERA_HEIGHT_M = 0.9
CUP_CAMERA_BACK_M = 0.15


def above_cup(camera: Camera, cup_xy_m, bottle_xy_m) -> Camera:
    """``camera`` aimed into the cup at ``cup_xy_m`` (m) from above and behind it, as seen from the
    bottle at ``bottle_xy_m``: CUP_CAMERA_BACK_M past the cup, CUP_CAMERA_HEIGHT_M up."""
    cup, bottle = np.asarray(cup_xy_m, dtype=float)[:2], np.asarray(bottle_xy_m, dtype=float)[:2]
    away = cup - bottle
    away = away / np.linalg.norm(away) if np.linalg.norm(away) > 1e-9 else np.array([1.0, 0.0])
    x, y = cup + CUP_CAMERA_BACK_M * away
    return dataclasses.replace(camera, position_m=(float(x), float(y), CUP_CAMERA_HEIGHT_M),
                               look_at_m=(float(cup[0]), float(cup[1]), 0.02))


class CameraRig:
    """The cameras of one env: `main` (the observation camera) and `extra` fixed RGB cameras
    (names in EXTRA_CAMERAS or Camera objects), plus the render() size (H, W) in pixels."""

    def __init__(self, main: Camera, extra=(), render_size=(240, 320)):
        self.main = main
        self.extra = [self._resolve(c) for c in extra]
        self.render_size = tuple(render_size)
        names = [c.name for c in self.all]
        if len(set(names)) != len(names):
            raise PourEnvError(f"camera names must be unique, got {names}")

    @staticmethod
    def _resolve(c) -> Camera:
        if isinstance(c, str):
            if c not in EXTRA_CAMERAS:
                raise PourEnvError(f"unknown extra camera {c!r}; valid: {sorted(EXTRA_CAMERAS)} or a Camera")
            c = EXTRA_CAMERAS[c]
        if not isinstance(c, Camera):
            raise PourEnvError(f"extra_cameras entries must be names or perception.Camera, got {c!r}")
        return c

    @property
    def all(self) -> list:
        return [self.main, *self.extra]

    def get(self, name: str) -> Camera:
        cams = {c.name: c for c in self.all}
        if name not in cams:
            raise PourEnvError(f"unknown camera {name!r}; this env has {sorted(cams)} "
                               f"(add fixed ones with extra_cameras=)")
        return cams[name]

    def mjcf(self) -> str:
        return "\n    ".join(c.mjcf() for c in self.all)

    def replace(self, cam: Camera) -> None:
        """Put ``cam`` in place of the extra camera of its name (a camera aimed anew)."""
        names = [c.name for c in self.extra]
        if cam.name not in names:
            raise PourEnvError(f"no extra camera {cam.name!r} to replace; this rig has {names}")
        self.extra[names.index(cam.name)] = cam

    def offscreen(self) -> tuple:
        """(width, height) of the offscreen buffer: the largest image any camera or render() makes."""
        cams = self.all
        return (max([c.width for c in cams] + [self.render_size[1]]),
                max([c.height for c in cams] + [self.render_size[0]]))
