"""The one place that adapts pytorch-kinematics to this project.

- **MJCF joint types (pytorch-kinematics 0.10, mujoco >= 4).** ``pytorch_kinematics.mjcf``
  looks each joint's type up in ``JOINT_TYPE_MAP``, keyed by ``mujoco.mjtJoint`` members; with
  mujoco 4 a model's ``joint.type[0]`` is an ``np.int32`` that no longer finds them
  (``KeyError: np.int32(3)``). :func:`serial_chain_from_mjcf` builds with the map keyed by
  ``int`` and restores it afterwards. ``tests/planning/test_pk_compat.py`` fails once upstream
  loads our descriptions without it: then delete :func:`_int_keyed_joint_types`.
- **Joint limits of MJCF.** pytorch-kinematics reads ``range`` but not ``limited``, so a
  continuous joint (no range) would come back limited to [0, 0]; the limits are read from
  the compiled MuJoCo model instead.
- **The chain as arrays.** :func:`serial_chain_arrays` reads each serial frame's fixed offset and
  joint (pytorch-kinematics' ``Frame`` objects) once, for the numpy kinematics of
  :class:`~lerobot_particle.planning.kinematics.SerialKinematics`.
- **float64.** Chains are moved to float64 (pytorch-kinematics builds its frames in float32:
  its forward kinematics of our arms agree with MuJoCo's to ~2e-8 m, far below the IK's
  tolerance of 2 mm).
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np

from ..geometry import GeometryError


@contextlib.contextmanager
def _int_keyed_joint_types():
    import pytorch_kinematics.mjcf as pk_mjcf

    original = pk_mjcf.JOINT_TYPE_MAP
    pk_mjcf.JOINT_TYPE_MAP = {int(k): v for k, v in original.items()}
    try:
        yield
    finally:
        pk_mjcf.JOINT_TYPE_MAP = original


def _serial(chain, tool_frame: str, path: Path):
    import pytorch_kinematics as pk
    import torch

    if chain.find_frame(tool_frame) is None:
        frames = chain.get_frame_names(exclude_fixed=False)
        raise GeometryError(f"robot description {path}: no frame {tool_frame!r} (its frames: {frames}); "
                            "name the tool frame with --policy.feasibility_tool_frame")
    return pk.SerialChain(chain, tool_frame).to(dtype=torch.float64)


def serial_chain_from_mjcf(path: Path, tool_frame: str):
    """(chain from the world body to ``tool_frame``, joint names, (n, 2) limits in rad) of an MJCF file."""
    import mujoco
    import pytorch_kinematics as pk

    model = mujoco.MjModel.from_xml_path(str(path))
    with _int_keyed_joint_types():
        chain = pk.build_chain_from_mjcf(Path(path).read_text())
    serial = _serial(chain, tool_frame, path)
    names = serial.get_joint_parameter_names()
    limits = np.empty((len(names), 2))
    for i, name in enumerate(names):
        j = model.joint(name)
        limits[i] = j.range if model.jnt_limited[j.id] else (-np.inf, np.inf)
    return serial, names, limits


def serial_chain_from_urdf(path: Path, tool_frame: str):
    """(chain from the root link to ``tool_frame``, joint names, (n, 2) limits in rad) of a URDF file."""
    import pytorch_kinematics as pk

    serial = _serial(pk.build_chain_from_urdf(Path(path).read_bytes()), tool_frame, path)
    low, high = serial.get_joint_limits()
    return serial, serial.get_joint_parameter_names(), np.stack([low, high], axis=1).astype(np.float64)


def serial_chain_arrays(chain):
    """A pytorch-kinematics serial chain as arrays, one row per frame from the root to the tool:
    the fixed offset (F, 4, 4) (the link's offset times the joint's, as pytorch-kinematics
    composes them), the joint index driving the frame (F,) (-1: fixed), the joint axis in the
    frame (F, 3) and whether the joint is prismatic (F,)."""
    frames = chain._serial_frames  # pytorch-kinematics' frames of the serial chain, root first
    names = list(chain.get_joint_parameter_names())
    offsets = np.repeat(np.eye(4)[None], len(frames), axis=0)
    joint = np.full(len(frames), -1)
    axes = np.zeros((len(frames), 3))
    prismatic = np.zeros(len(frames), dtype=bool)
    for i, f in enumerate(frames):
        for offset in (f.link.offset, f.joint.offset):
            if offset is not None:
                offsets[i] = offsets[i] @ offset.get_matrix().detach().cpu().double().numpy()[0]
        if f.joint.joint_type != "fixed":
            joint[i] = names.index(f.joint.name)
            axes[i] = f.joint.axis.detach().cpu().double().numpy()
            prismatic[i] = f.joint.joint_type == "prismatic"
    return offsets, joint, axes, prismatic
