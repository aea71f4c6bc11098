"""Keeping clear of the scene cloud: the held body, the clash test, selection without an arm and the
feasibility search with one (known answers on synthetic candidates)."""

import numpy as np
import pytest
from test_planner import FRANKA_HOME_RAD, TOOL

from lerobot_particle.planning import ArmState, Planner, PlannerConfig, get_arm, obstacles, tool_pose_and_jacobian
from lerobot_particle.planning.actions import world_displacements
from lerobot_particle.planning.obstacles import arm_points, carried, clash_steps, clearance, held_body_points, lift_over_cloud


def _half_shell(radius=0.036, height=0.2, centre=(0.4, 0.1)):
    a = np.linspace(-np.pi / 2, np.pi / 2, 20)  # the camera's half
    return np.array([[centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t), z]
                     for t in a for z in np.linspace(0.0, height, 6)])


def test_the_held_body_is_the_whole_cylinder_the_half_shell_spans():
    body = held_body_points(_half_shell())
    r = np.linalg.norm(body[:, :2] - [0.4, 0.1], axis=1)
    np.testing.assert_allclose(r, 0.036, atol=1e-6)
    assert body[:, 0].min() == pytest.approx(0.4 - 0.036, abs=1e-6)  # the half the camera does not see
    assert body[:, 2].min() == pytest.approx(0.0) and body[:, 2].max() == pytest.approx(0.2)


def test_clash_steps_and_clearance_known_answers():
    obstacle = np.array([[0.0, 0.0, 0.0]])
    points = np.array([[[[0.05, 0, 0]], [[0.01, 0, 0]]]])  # (R=1, K=2, P=1, 3)
    assert clash_steps(points, obstacle, 0.02).tolist() == [[False, True]]
    assert clash_steps(points, obstacle, 0.02, checked=np.array([[True, False]])).tolist() == [[False, False]]
    assert clash_steps(points, np.zeros((0, 3)), 0.02).tolist() == [[False, False]]
    assert clearance(points, obstacle) == pytest.approx(0.01)
    D = np.eye(4)
    D[:3, 3] = [0.1, 0, 0]
    np.testing.assert_allclose(carried(np.zeros((1, 3)), D[None]), [[[0.1, 0, 0]]])


def _straight_path(steps=60, length_m=0.3):
    D = np.tile(np.eye(4), (steps, 1, 1))
    D[:, 0, 3] = np.linspace(0.0, length_m, steps)
    return D


def _box(x=(0.13, 0.17), y=(-0.05, 0.05), z=(0.0, 0.10), n=5):
    return np.array([[a, b, c] for a in np.linspace(*x, n) for b in np.linspace(*y, n) for c in np.linspace(*z, n)])


def test_the_lift_over_the_cloud_clears_a_box_on_the_path_and_only_there():
    body = held_body_points(_half_shell(centre=(0.0, 0.0)))  # 20 cm tall, standing on the table
    D = _straight_path()
    lifted, height = lift_over_cloud(D, body, _box(), 0.02, margin_m=0.0)
    assert clearance(carried(body, D), _box()) < 0.01  # the path as it was runs into the box
    assert height == pytest.approx(0.12, abs=1e-6)  # the box's top plus the clearance, under the body's lowest point
    assert clearance(carried(body, lifted), _box()) >= 0.02 - 1e-6
    assert lift_over_cloud(D, body, _box(), 0.02)[1] == pytest.approx(0.12 + obstacles.CLOUD_LIFT_MARGIN_M, abs=1e-6)
    np.testing.assert_allclose(lifted[[0, -1], 2, 3], 0.0, atol=1e-12)  # starts and ends where it was
    np.testing.assert_allclose(lifted[:, :2, :], D[:, :2, :])  # only raised
    assert np.all(np.diff(lifted[:, 2, 3][:30]) >= -1e-12)  # ramps in without a dip


def test_the_lift_over_the_cloud_leaves_a_clear_path_and_a_shelf_above_alone():
    body = held_body_points(_half_shell(centre=(0.0, 0.0)))
    D = _straight_path()
    for cloud in (_box(y=(0.2, 0.3)), _box(z=(0.25, 0.27)), np.zeros((0, 3))):  # beside the path; above the bottle's top
        lifted, height = lift_over_cloud(D, body, cloud, 0.02)
        assert height == 0.0 and np.array_equal(lifted, D)
    with pytest.raises(Exception, match="clearance > 0"):
        lift_over_cloud(D, body, _box(), 0.0)


def test_the_arm_points_cover_its_links_between_the_joints():
    from lerobot_particle.planning.kinematics import joint_positions

    arm = get_arm("franka")
    T_tool, _ = tool_pose_and_jacobian(arm, FRANKA_HOME_RAD[None], TOOL)
    points = arm_points(arm, FRANKA_HOME_RAD[None, None], T_tool[None])[0, 0]
    axes = joint_positions(arm, FRANKA_HOME_RAD[None], first_joint=2)[0]
    for a, b in zip(axes[:-1], axes[1:]):  # every link's middle is within a few cm of a checked point
        assert np.linalg.norm(points - (a + b) / 2, axis=1).min() < 0.03
    assert np.linalg.norm(points - T_tool[0, :3, 3], axis=1).min() < 0.031  # and the hand down to the tool point


def _wall_on_path(plan, scene):
    """A small cloud on the path of the selected plan's carried bottle, halfway through it."""
    body = held_body_points(scene["moving"] + scene["centre"])
    path = carried(body, world_displacements(plan.poses_world @ np.linalg.inv(plan.poses_world[0]), np.zeros(3)))
    return path[len(path) // 2].mean(axis=0)[None] + np.random.default_rng(0).normal(scale=0.002, size=(20, 3))


def test_selection_skips_the_candidates_whose_bottle_would_hit_the_cloud(scene):
    planner = Planner(PlannerConfig())
    free = planner.plan_candidates("pour", scene["candidates"], scene["moving"], scene["cup"], scene["centre"],
                                   lambda _: scene["stats"])
    wall = _wall_on_path(free, scene)
    res = planner.plan_candidates("pour", scene["candidates"], scene["moving"], scene["cup"], scene["centre"],
                                  lambda _: scene["stats"], obstacle_world=wall)
    assert free.plan.index == 0 and res.plan.index != 0
    assert res.obstacle_clearance_m >= PlannerConfig().obstacle_clearance_m and free.obstacle_clearance_m is None
    blind = Planner(PlannerConfig(obstacle_clearance_m=None))  # the check off: the cloud changes nothing
    assert blind.plan_candidates("pour", scene["candidates"], scene["moving"], scene["cup"], scene["centre"],
                                 lambda _: scene["stats"], obstacle_world=wall).plan.index == 0


def test_the_feasibility_search_looks_on_where_the_arm_or_bottle_would_hit_the_cloud(scene):
    arm = get_arm("franka")
    T_tool, _ = tool_pose_and_jacobian(arm, FRANKA_HOME_RAD[None], TOOL)
    state = ArmState(q_rad=FRANKA_HOME_RAD, T_base_tool=T_tool[0])
    shifted = {**scene, "centre": scene["centre"] + T_tool[0, :3, 3] - (scene["moving"].mean(axis=0) + scene["centre"])}
    planner = Planner(PlannerConfig(feasibility_arm="franka", feasibility_max_candidates=6))

    def plan(obstacle=None):
        return planner.plan_candidates("pour", shifted["candidates"], shifted["moving"], shifted["cup"], shifted["centre"],
                                       lambda _: shifted["stats"], state, obstacle)
    free = plan()
    wall = _wall_on_path(free, shifted)
    res = plan(wall)
    assert res.obstacle_clearance_m >= planner.config.obstacle_clearance_m or not res.feasibility.feasible
    assert (res.plan.index, res.feasibility.spin_deg, res.feasibility.pose_reference) != (
        free.plan.index, free.feasibility.spin_deg, free.feasibility.pose_reference)


def test_a_bad_clearance_is_a_typed_error():
    from lerobot_particle.policy import ParticleDiffusionConfig
    from lerobot_particle.policy.errors import ParticlePolicyError
    from lerobot_particle.policy.execution import planner_config

    cfg = ParticleDiffusionConfig()
    cfg.obstacle_clearance_m = -0.01
    with pytest.raises(ParticlePolicyError, match="obstacle_clearance_m: expected metres > 0"):
        planner_config(cfg)


def test_a_held_body_that_would_graze_the_cup_is_carried_over_its_rim(scene):
    """The synthetic pour's bottle, held from the first frame (the lifted protocol), passes through the
    cup's wall below its rim on every unlifted row: the search executes the path lifted over the cup
    (its last row), feasible, and the carried body stays out of the cup's cylinder below the rim at
    every step; without the held body the lift is never tried."""
    from lerobot_particle.geometry import vertical_axis_xy

    arm = get_arm("franka")
    T_tool, _ = tool_pose_and_jacobian(arm, FRANKA_HOME_RAD[None], TOOL)
    shifted = {**scene, "centre": scene["centre"] + T_tool[0, :3, 3] - (scene["moving"].mean(axis=0) + scene["centre"])}
    body = held_body_points(shifted["moving"] + shifted["centre"])
    planner = Planner(PlannerConfig(feasibility_arm="franka", feasibility_max_candidates=6))

    def plan(held):
        state = ArmState(q_rad=FRANKA_HOME_RAD, T_base_tool=T_tool[0], held_points_tool=held)
        return planner.plan_candidates("pour", shifted["candidates"], shifted["moving"], shifted["cup"], shifted["centre"],
                                       lambda _: shifted["stats"], state)
    free, held = plan(None), plan(carried(body, np.linalg.inv(T_tool[0])))
    assert free.feasibility.lift_m == 0.0
    assert held.feasibility.feasible and held.feasibility.lift_m > 0.02
    cup = shifted["cup"] + shifted["centre"]
    axis, _ = vertical_axis_xy(cup)
    radius, top = np.linalg.norm(cup[:, :2] - axis, axis=1).max(), cup[:, 2].max()
    moved = carried(body, held.poses_world @ np.linalg.inv(held.poses_world[0]))  # (K, P, 3)
    inside = (np.linalg.norm(moved[..., :2] - axis, axis=-1) < radius) & (moved[..., 2] < top)
    assert not inside.any()
    unlifted = carried(body, free.poses_world @ np.linalg.inv(free.poses_world[0]))
    assert ((np.linalg.norm(unlifted[..., :2] - axis, axis=-1) < radius) & (unlifted[..., 2] < top)).any()


def test_the_lifted_protocol_holds_the_observed_bottle_from_the_first_frame():
    """arm_states: in the lifted protocol the held body is the observed cloud's upright cylinder, kept in
    the tool frame; the full task gives its own (its bottle is not held at the first frame)."""
    from lerobot_particle.geometry.transforms import matrix_to_quaternion_wxyz
    from lerobot_particle.policy import ParticleDiffusionConfig
    from lerobot_particle.policy.execution import arm_states

    arm = get_arm("franka")
    T_tool, _ = tool_pose_and_jacobian(arm, FRANKA_HOME_RAD[None], TOOL)
    quat = matrix_to_quaternion_wxyz(T_tool[0, :3, :3])
    state = np.concatenate([T_tool[0, :3, 3], quat, FRANKA_HOME_RAD])[None]
    cloud = _half_shell()[None]
    lifted = arm_states(ParticleDiffusionConfig(device="cpu", feasibility_arm="franka"), state, 1, None, cloud)[0]
    world = carried(lifted.held_points_tool, lifted.T_base_tool)
    np.testing.assert_allclose(world, held_body_points(cloud[0]), atol=1e-9)
    full = ParticleDiffusionConfig(device="cpu", feasibility_arm="franka", protocol="full")
    assert arm_states(full, state, 1, None, cloud)[0].held_points_tool is None
