"""The numpy kinematics (``SerialKinematics``) against pytorch-kinematics' own on every shipped
arm, and the IK's rotation vectors against scipy's, across the whole range of angles."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from lerobot_particle.planning.feasibility import rotation_vectors
from lerobot_particle.planning.kinematics import joint_positions, load_arm, tool_pose_and_jacobian


@pytest.mark.parametrize("name", ["franka", "kinova", "ur5e"])
def test_poses_jacobians_and_joint_points_equal_pytorch_kinematics(name):
    arm = load_arm(name)
    q = np.random.default_rng(1).uniform(-2.5, 2.5, (32, arm.n_joints))
    T_frame_tool = np.eye(4)
    T_frame_tool[:3, 3] = [0.01, -0.02, 0.05]
    tool, J, points = tool_pose_and_jacobian(arm, q, T_frame_tool, with_joint_positions=True)
    with torch.inference_mode():
        frames = arm.chain.forward_kinematics_tensor(torch.from_numpy(q))
        J_pk, T_pk = (x.numpy() for x in arm.chain.jacobian_tensor(torch.from_numpy(q), ret_eef_pose=True,
                                                                   all_transforms=frames))
    expected_tool = T_pk @ T_frame_tool
    lever = expected_tool[:, :3, 3] - T_pk[:, :3, 3]  # v_tool = v_frame + w x (p_tool - p_frame)
    expected_J = np.concatenate([J_pk[:, :3] + np.cross(J_pk[:, 3:], lever[:, :, None], axis=1), J_pk[:, 3:]], axis=1)
    np.testing.assert_allclose(tool, expected_tool, atol=1e-12)
    np.testing.assert_allclose(J, expected_J, atol=1e-12)
    np.testing.assert_array_equal(points, joint_positions(arm, q))
    assert points.shape == (32, arm.n_joints - 2, 3)


@pytest.mark.parametrize("largest", [1e-9, 1e-3, 0.5, 2.0, 2.6, 3.0, np.pi])
def test_rotation_vectors_are_scipys(largest):
    rng = np.random.default_rng(2)
    axes = rng.normal(size=(500, 3))
    v = axes / np.linalg.norm(axes, axis=1, keepdims=True) * rng.uniform(0.0, largest, (500, 1))
    R = Rotation.from_rotvec(v).as_matrix()
    np.testing.assert_allclose(rotation_vectors(R), Rotation.from_matrix(R).as_rotvec(), atol=1e-12)
