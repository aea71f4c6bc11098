"""Arm kinematics for planning-time feasibility checks, read from the arm's robot description.

An arm is one robot description file, URDF or MJCF: one of those ``gym_pour`` ships (by name,
:data:`KNOWN_ARMS`; the env builds its simulated arm from the same file) or a user's own (by
path). pytorch-kinematics builds the serial chain from the file's root to the tool frame (a
link, body or site; "tcp" by default); :class:`SerialKinematics` evaluates it in numpy
(float64, batched): forward kinematics, joint points and geometric Jacobians, checked against
pytorch-kinematics' own when the arm is loaded. The IK calls them a few hundred times per plan,
and numpy skips pytorch-kinematics' per-call overhead (``benchmarks/bench_plan_times.py``).
The poses are in the chain root's frame, the frame ``observation.state`` reports the tool in:
for an MJCF the world body (gym_pour's descriptions place their base in the world: the Franka
at the origin, the Kinova 0.15 m and the UR5e 0.30 m behind it), for a URDF its root link (put
the mounting in the URDF as a fixed joint from a root link when the tool pose is reported in a
frame other than the base).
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
class SerialKinematics:
    """A serial chain as arrays: joint j's frame is the previous joint's frame (the base for the
    first) times the fixed ``before[j]`` (4, 4) times the joint's motion about or along its axis
    ``axes[j]`` (its own coordinates; ``prismatic[j]``: along); the tool frame is the last joint's
    frame times ``after`` (4, 4). Built from the chain's frames by :meth:`from_frames`."""

    before: np.ndarray  # (J, 4, 4)
    axes: np.ndarray  # (J, 3)
    prismatic: np.ndarray  # (J,)
    after: np.ndarray  # (4, 4)

    @classmethod
    def from_frames(cls, offsets, joint, axes, prismatic) -> SerialKinematics:
        """From every frame of the chain, root first (:func:`~.pk_compat.serial_chain_arrays`: the
        fixed offsets (F, 4, 4), the joint index per frame (-1: fixed), its axis and kind); the
        fixed frames between two joints fold into one offset."""
        before, kept_axes, kept_prismatic, T = [], [], [], np.eye(4)
        for offset, j, axis, slide in zip(offsets, joint, axes, prismatic):
            T = T @ offset
            if j >= 0:
                if j != len(before):
                    raise GeometryError(f"the chain's joints are not in order ({list(joint)})")
                before.append(T)
                kept_axes.append(axis)
                kept_prismatic.append(bool(slide))
                T = np.eye(4)
        return cls(np.array(before), np.array(kept_axes), np.array(kept_prismatic), T)

    def frames(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(joint frames (J, B, 4, 4), tool frames (B, 4, 4)), base frame, for joint values ``q``
        (B, J) (rad, m)."""
        B, J = q.shape
        K = np.zeros((J, 3, 3))  # the cross-product matrices of the axes
        K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -self.axes[:, 2], self.axes[:, 1], -self.axes[:, 0]
        K = K - np.swapaxes(K, 1, 2)
        s, c = np.sin(q)[..., None, None], np.cos(q)[..., None, None]
        motion = np.zeros((J, B, 4, 4))
        motion[..., 3, 3] = 1.0
        motion[..., :3, :3] = np.swapaxes(np.eye(3) + s * K + (1.0 - c) * (K @ K), 0, 1)  # Rodrigues
        for j in np.nonzero(self.prismatic)[0]:
            motion[j, :, :3, :3] = np.eye(3)
            motion[j, :, :3, 3] = q[:, j, None] * self.axes[j]
        out = np.empty((J, B, 4, 4))
        T = np.broadcast_to(self.before[0], (B, 4, 4))
        for j in range(J):
            T = (T if j == 0 else T @ self.before[j]) @ motion[j]
            out[j] = T
        return out, T @ self.after

    def jacobian(self, frames: np.ndarray, point: np.ndarray) -> np.ndarray:
        """Geometric Jacobians (B, 6, J) of ``point`` (B, 3) (base frame, m) rigidly moved with the
        tool, from the joint frames (J, B, 4, 4): rows the point's linear velocity (m per rad or
        m), then the angular velocity."""
        z = np.einsum("jbkl,jl->bjk", frames[:, :, :3, :3], self.axes)  # (B, J, 3) the axes, base frame
        r = point[:, None, :] - np.swapaxes(frames[:, :, :3, 3], 0, 1)  # (B, J, 3) joint to point
        cross = np.stack([z[..., 1] * r[..., 2] - z[..., 2] * r[..., 1], z[..., 2] * r[..., 0] - z[..., 0] * r[..., 2],
                          z[..., 0] * r[..., 1] - z[..., 1] * r[..., 0]], axis=-1)
        slide = self.prismatic[None, :, None]
        return np.swapaxes(np.concatenate([np.where(slide, z, cross), np.where(slide, 0.0, z)], axis=2), 1, 2)


@dataclass(frozen=True)
class ArmKinematics:
    """A serial arm read from ``path``: ``joint_names`` in chain order, ``joint_limits_rad``
    (n, 2) (+-inf for continuous joints), the pytorch-kinematics chain to ``tool_frame`` and
    the same chain as numpy arrays (``serial``)."""

    name: str
    path: Path
    tool_frame: str
    joint_names: tuple[str, ...]
    joint_limits_rad: np.ndarray = field(repr=False)
    chain: object = field(repr=False, compare=False)
    serial: SerialKinematics = field(repr=False, compare=False)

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
    serial = SerialKinematics.from_frames(*pk_compat.serial_chain_arrays(chain))
    _check_against_chain(serial, chain, len(names), f"arm {arm!r} ({path})")
    return ArmKinematics(name=arm if arm in KNOWN_ARMS else path.stem, path=path, tool_frame=tool_frame,
                         joint_names=tuple(names), joint_limits_rad=limits, chain=chain, serial=serial)


def _check_against_chain(serial: SerialKinematics, chain, n: int, what: str) -> None:
    """The numpy kinematics give pytorch-kinematics' tool poses (to 1e-9 m / rad) at a few
    seeded joint vectors, else a GeometryError: a description they read differently is refused."""
    import torch

    q = np.random.default_rng(0).uniform(-2.0, 2.0, (4, n))
    with torch.inference_mode():
        expected = chain.forward_kinematics(torch.from_numpy(q)).get_matrix().numpy()
    got = serial.frames(q)[1]
    if not np.allclose(got, expected, atol=1e-9):
        raise GeometryError(f"{what}: the chain's numpy kinematics disagree with pytorch-kinematics' by "
                            f"{np.abs(got - expected).max():.2e}; is a joint of an unsupported type in the chain?")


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
    return arm.serial.frames(_joint_angles(arm, q))[1]


def joint_positions(arm: ArmKinematics, q, first_joint: int = 3) -> np.ndarray:
    """Positions (B, n - first_joint + 1, 3) (m, base frame) of the joint axes' points from
    joint ``first_joint`` (1-based) on, for ``q`` (B, n): the elbow and the wrist of an arm,
    the parts that can swing into the table (joints 1 and 2 stay at the mounting)."""
    joints, _ = arm.serial.frames(_joint_angles(arm, q))
    return np.swapaxes(joints[first_joint - 1:, :, :3, 3], 0, 1)


def tool_pose_and_jacobian(arm: ArmKinematics, q, T_frame_tool, *, with_joint_positions: bool = False):
    """Poses (B, 4, 4) and geometric Jacobians (B, 6, n) (rows: linear velocity of the tool
    point in m/rad, then angular velocity), base frame, of the tool ``T_frame_tool`` (4, 4)
    rigidly attached to the arm's tool frame, for ``q`` (B, n). ``with_joint_positions``: also
    :func:`joint_positions` (B, n - 2, 3), from the same forward kinematics (no second call)."""
    joints, frame = arm.serial.frames(_joint_angles(arm, q))
    tool = frame @ np.asarray(T_frame_tool, dtype=np.float64)
    J = arm.serial.jacobian(joints, tool[:, :3, 3])
    if not with_joint_positions:
        return tool, J
    return tool, J, np.swapaxes(joints[2:, :, :3, 3], 0, 1)
