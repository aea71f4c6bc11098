"""Arm kinematics for planning-time feasibility checks, read from the arm's robot description.

An arm is one robot description file, URDF or MJCF: one of those ``gym_pour`` ships (by name,
:data:`KNOWN_ARMS`; the env builds its simulated arm from the same file) or a user's own (by
path). pytorch-kinematics builds the serial chain from the file's root to the tool frame (a
link, body or site; "tcp" by default) and gives batched forward kinematics and geometric
Jacobians in float64 on the CPU. The poses are in the chain root's frame, the frame
``observation.state`` reports the tool in: for an MJCF the world body (gym_pour's descriptions
place their base in the world: the Franka at the origin, the Kinova 0.15 m and the UR5e 0.30 m
behind it), for a URDF its root link (put the mounting in the URDF as a fixed joint from a root link
when the tool pose is reported in a frame other than the base).
"""

from __future__ import annotations

import functools
import importlib.util
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..geometry import GeometryError

#: The arms gym_pour ships, by name: their description files in ``gym_pour/descriptions``.
KNOWN_ARMS = {"franka": "franka_panda.xml", "kinova": "kinova_gen3.xml", "ur5e": "ur5e.xml"}
DESCRIPTION_SUFFIXES = (".urdf", ".xml", ".mjcf")
DEFAULT_TOOL_FRAME = "tcp"


def description_path(arm: str) -> Path:
    """The robot description file of ``arm``: a name in :data:`KNOWN_ARMS` or a path to a URDF /
    MJCF file."""
    if arm in KNOWN_ARMS:
        spec = importlib.util.find_spec("gym_pour")  # its data only: gym_pour's code is not imported
        if spec is None or not spec.submodule_search_locations:
            raise GeometryError(f"arm {arm!r}: the gym_pour package that ships its description is not installed")
        return Path(next(iter(spec.submodule_search_locations))) / "descriptions" / KNOWN_ARMS[arm]
    path = Path(arm).expanduser()
    if path.suffix.lower() not in DESCRIPTION_SUFFIXES:
        raise GeometryError(f"arm {arm!r}: expected one of {sorted(KNOWN_ARMS)} or a path to a robot description "
                            f"({' / '.join(DESCRIPTION_SUFFIXES)} file)")
    if not path.is_file():
        raise GeometryError(f"arm {arm!r}: no such robot description file")
    return path


@dataclass(frozen=True)
class ArmKinematics:
    """A serial arm read from ``path``: ``joint_names`` in chain order, ``joint_limits_rad``
    (n, 2) (+-inf for continuous joints) and the pytorch-kinematics chain to ``tool_frame``."""

    name: str
    path: Path
    tool_frame: str
    joint_names: tuple[str, ...]
    joint_limits_rad: np.ndarray = field(repr=False)
    chain: object = field(repr=False, compare=False)

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def limits(self) -> np.ndarray:
        """(n, 2) lower / upper joint limits (rad), +-inf for continuous joints."""
        return self.joint_limits_rad


@functools.cache
def load_arm(arm: str, tool_frame: str = DEFAULT_TOOL_FRAME) -> ArmKinematics:
    """The arm ``arm`` (a name in :data:`KNOWN_ARMS` or a description's path), its chain ending
    at ``tool_frame``."""
    from . import pk_compat

    path = description_path(arm)
    try:
        if path.suffix.lower() == ".urdf":
            chain, names, limits = pk_compat.serial_chain_from_urdf(path, tool_frame)
        else:
            chain, names, limits = pk_compat.serial_chain_from_mjcf(path, tool_frame)
    except GeometryError:
        raise
    except Exception as err:  # the parsers raise anything from KeyError to XML errors
        raise GeometryError(f"arm {arm!r}: cannot read the robot description {path} ({type(err).__name__}: {err})") from err
    if len(names) < 6:
        raise GeometryError(f"arm {arm!r}: the chain to {tool_frame!r} has {len(names)} joints; a pose in 3-D needs >= 6")
    return ArmKinematics(name=arm if arm in KNOWN_ARMS else path.stem, path=path, tool_frame=tool_frame,
                         joint_names=tuple(names), joint_limits_rad=limits, chain=chain)


def get_arm(name: str) -> ArmKinematics:
    """The arm ``name`` with the default tool frame (:func:`load_arm`)."""
    return load_arm(name)


def _joint_angles(arm: ArmKinematics, q) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != arm.n_joints or not np.all(np.isfinite(q)):
        raise GeometryError(f"q: expected finite joint angles (B, {arm.n_joints}) in rad for arm {arm.name!r}, "
                            f"got shape {q.shape}")
    return q


def forward_kinematics(arm: ArmKinematics, q) -> np.ndarray:
    """Poses (B, 4, 4) of the arm's tool frame for joint angles ``q`` (B, n) (rad), base frame."""
    import torch

    q = _joint_angles(arm, q)
    with torch.inference_mode():
        return arm.chain.forward_kinematics(torch.from_numpy(q)).get_matrix().numpy().copy()


def _joint_point_indices(arm: ArmKinematics, first_joint: int) -> list[int]:
    """pytorch-kinematics' frame indices of the joints from ``first_joint`` (1-based) on."""
    serial = arm.chain._serial_frames  # pytorch-kinematics' frames of the serial chain, root first
    names = [f.name for f in serial if f.joint.joint_type != "fixed"][first_joint - 1:]
    return [arm.chain.frame_to_idx[name] for name in names]


def joint_positions(arm: ArmKinematics, q, first_joint: int = 3) -> np.ndarray:
    """Positions (B, n - first_joint + 1, 3) (m, base frame) of the joint axes' points from
    joint ``first_joint`` (1-based) on, for ``q`` (B, n): the elbow and the wrist of an arm,
    the parts that can swing into the table (joints 1 and 2 stay at the mounting)."""
    import torch

    q = _joint_angles(arm, q)
    with torch.inference_mode():
        frames = arm.chain.forward_kinematics_tensor(torch.from_numpy(q)).numpy()
    return np.swapaxes(frames[_joint_point_indices(arm, first_joint), :, :3, 3], 0, 1)


def tool_pose_and_jacobian(arm: ArmKinematics, q, T_frame_tool, *, with_joint_positions: bool = False):
    """Poses (B, 4, 4) and geometric Jacobians (B, 6, n) (rows: linear velocity of the tool
    point in m/rad, then angular velocity), base frame, of the tool ``T_frame_tool`` (4, 4)
    rigidly attached to the arm's tool frame, for ``q`` (B, n). ``with_joint_positions``: also
    :func:`joint_positions` (B, n - 2, 3), from the same forward kinematics (no second call)."""
    import torch

    q = _joint_angles(arm, q)
    with torch.inference_mode():
        frames = arm.chain.forward_kinematics_tensor(torch.from_numpy(q))
        J, T_frame = arm.chain.jacobian_tensor(torch.from_numpy(q), ret_eef_pose=True, all_transforms=frames)
        J, T_frame = J.numpy(), T_frame.numpy()
    tool = T_frame @ np.asarray(T_frame_tool, dtype=np.float64)
    # v_tool = v_frame + w x (p_tool - p_frame)
    lever = tool[:, :3, 3] - T_frame[:, :3, 3]
    J_v = J[:, :3] + np.cross(J[:, 3:], lever[:, :, None], axis=1)
    J_tool = np.concatenate([J_v, J[:, 3:]], axis=1)
    if not with_joint_positions:
        return tool, J_tool
    return tool, J_tool, np.swapaxes(frames.numpy()[_joint_point_indices(arm, 3), :, :3, 3], 0, 1)
