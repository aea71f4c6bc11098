"""The planner without the model: synthetic candidates → selection → poses → feasibility → actions."""

import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lerobot_particle import geometry as g
from lerobot_particle.planning import ArmState, Planner, PlannerConfig, get_arm, tool_pose_and_jacobian

TOOL = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.1], [0, 0, 0, 1]], dtype=float)
FRANKA_HOME_RAD = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])


def _plan(planner, scene, arm_state=None, label="pour"):
    return planner.plan_candidates(label, scene["candidates"], scene["moving"], scene["cup"], scene["centre"],
                                   lambda _: scene["stats"], arm_state)


def test_the_planner_does_not_need_torch():
    code = "import sys, lerobot_particle.planning; assert 'torch' not in sys.modules, 'planning imported torch'"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


def test_selection_picks_the_candidate_matching_the_statistics(scene):
    res = _plan(Planner(PlannerConfig()), scene)
    assert res.plan.index == 0 and res.plan.scores[0] == pytest.approx(0.0, abs=1e-9)
    assert res.feasibility is None and res.label == "pour"
    # single inference executes candidate 0 whatever its score; a shifted statistic moves selection
    single = Planner(PlannerConfig(use_selection=False, use_rotation_correction=False, pour_point_correction=()))
    assert single.plan_candidates("pour", scene["candidates"], scene["moving"], scene["cup"], scene["centre"],
                                  lambda _: pytest.fail("statistics asked for")).plan.index == 0


def test_actions_replay_the_world_poses(scene):
    res = _plan(Planner(PlannerConfig()), scene)
    K = len(res.actions)
    assert res.poses_world.shape == (K, 4, 4) and res.actions.dtype == np.float32
    np.testing.assert_allclose(res.actions[0], [0, 0, 0, 1, 0, 0, 0], atol=1e-6)
    # anchored: the plan starts on the observed cloud's centroid, in the world frame
    np.testing.assert_allclose(res.poses_world[0, :3, 3], scene["moving"].mean(axis=0) + scene["centre"], atol=1e-9)
    for t in (K // 2, K - 1):
        D = np.eye(4)
        D[:3, :3] = Rotation.from_quat(res.actions[t, 3:].astype(float), scalar_first=True).as_matrix()
        D[:3, 3] = res.actions[t, :3]
        np.testing.assert_allclose(D @ res.poses_world[0], res.poses_world[t], atol=1e-4)
    # retimed: no step turns more than the limit
    steps = g.rotation_angle(res.poses_world[1:, :3, :3] @ np.swapaxes(res.poses_world[:-1, :3, :3], 1, 2))
    assert np.degrees(steps).max() <= PlannerConfig().max_rotation_step_deg + 1e-6


def test_a_chain_continues_from_the_previous_stage(scene):
    calls = []

    def sample(moving_world, target_world, label):
        calls.append((label, moving_world.mean(axis=0)))
        return scene["candidates"], moving_world - scene["centre"], scene["cup"], scene["centre"]

    # the second pour starts tilted: no opening to read; every stage one frame a step (stage_steps={})
    planner = Planner(PlannerConfig(pour_point_correction=(), stage_steps={}))
    moving_world = scene["moving"] + scene["centre"]
    one = planner.plan_chain(["pour"], moving_world, scene["cup"] + scene["centre"], sample, lambda _: scene["stats"])
    two = planner.plan_chain(["pick", "pour"], moving_world, scene["cup"] + scene["centre"], sample,
                             lambda _: scene["stats"])
    assert [s.label for s in two.stages] == ["pick", "pour"]
    assert len(two.actions) == 2 * len(one.actions) - 1
    # the second stage starts where the first one's motion ended
    end = one.poses_world[-1] @ np.linalg.inv(one.poses_world[0])
    np.testing.assert_allclose(calls[-1][1], end[:3, :3] @ calls[-2][1] + end[:3, 3], atol=1e-9)


def test_feasibility_reports_the_executed_attempt(scene):
    arm = get_arm("franka")
    T_tool, _ = tool_pose_and_jacobian(arm, FRANKA_HOME_RAD[None], TOOL)
    # put the scene in front of the arm, the bottle at the tool
    state = ArmState(q_rad=FRANKA_HOME_RAD, T_base_tool=T_tool[0])
    offset = T_tool[0, :3, 3] - (scene["moving"].mean(axis=0) + scene["centre"])
    shifted = {**scene, "centre": scene["centre"] + offset}
    planner = Planner(PlannerConfig(feasibility_arm="franka", feasibility_max_candidates=3))
    res = _plan(planner, shifted, state)
    f = res.feasibility
    assert f.arm == "franka" and 1 <= f.tried <= 3 and f.spin_deg in planner.config.feasibility_spins_deg
    assert f.q_end.shape == (7,) and f.pose_reference in ("first", "previous")
    assert f.feasible == (f.first_failure == -1)
    if f.feasible:
        assert f.min_margin_rad >= math.radians(planner.config.feasibility_min_margin_deg)


def test_an_arm_state_without_an_arm_is_an_error(scene):
    with pytest.raises(g.GeometryError, match="feasibility_arm"):
        _plan(Planner(PlannerConfig()), scene, ArmState(np.zeros(7), np.eye(4)))
    with pytest.raises(g.GeometryError, match="pose_reference"):
        Planner(PlannerConfig(pose_reference="sideways"))


def test_from_config_reads_the_policy_fields():
    class Cfg:
        pass

    cfg = Cfg()
    for f in PlannerConfig.__dataclass_fields__:
        setattr(cfg, f, getattr(PlannerConfig(), f))
    cfg.use_selection = False
    assert PlannerConfig.from_config(cfg) == PlannerConfig(use_selection=False)


def test_the_first_feasible_attempt_is_executed_even_when_an_infeasible_one_reached_further(scene):
    """Retimed paths differ in length: an infeasible attempt may follow more steps than a
    feasible, shorter one; the feasible one must win."""
    from lerobot_particle.planning import planner as planner_module

    class ScriptedArm(Planner):
        def __init__(self, outcomes):
            super().__init__(PlannerConfig(feasibility_arm="franka", feasibility_max_candidates=3))
            self.outcomes = iter(outcomes)

        def _follow_batch(self, paths, **kw):
            attempts = []
            for plan, poses, reference in paths:
                feasible, reach = next(self.outcomes)
                ik = planner_module.TrackIK(q=np.zeros((1, len(poses), 7)), reached=np.ones((1, len(poses)), bool),
                                            margin_rad=np.ones((1, len(poses))),
                                            first_failure=np.array([-1 if feasible else reach]))
                attempts.append(planner_module._Attempt(feasible=feasible, reach=reach, plan=plan, poses=poses,
                                                        D_world=planner_module.world_displacements(
                                                            poses, kw["cup_centre"]), ik=ik, spin_index=0, pose_reference=reference))
            return attempts

    state = ArmState(q_rad=FRANKA_HOME_RAD, T_base_tool=np.eye(4))
    planner = ScriptedArm([(False, 500), (True, 100)] + [(False, 10)] * 4)
    res = _plan(planner, scene, state)
    assert res.feasibility.feasible and res.feasibility.tried == 1 and res.feasibility.pose_reference == "previous"
    planner = ScriptedArm([(False, 50), (False, 80)] + [(False, 10)] * 4)
    res = _plan(planner, scene, state)
    assert not res.feasibility.feasible and res.feasibility.tried == 3 and res.feasibility.first_failure == 80


def test_the_batched_search_executes_what_trying_pairs_one_by_one_does(scene, monkeypatch):
    """The feasibility search batches its (candidate, pose reference) pairs (SEARCH_BATCH_PAIRS);
    one pair per batch is the plain sequential search: both must execute the same plan, bit for bit."""
    from lerobot_particle.planning import planner as planner_module

    arm = get_arm("franka")
    T_tool, _ = tool_pose_and_jacobian(arm, FRANKA_HOME_RAD[None], TOOL)
    state = ArmState(q_rad=FRANKA_HOME_RAD, T_base_tool=T_tool[0])
    offset = T_tool[0, :3, 3] - (scene["moving"].mean(axis=0) + scene["centre"])
    shifted = {**scene, "centre": scene["centre"] + offset}
    # a margin so wide that the first pairs fail: the search goes on to the later batches
    cfg = PlannerConfig(feasibility_arm="franka", feasibility_max_candidates=6, feasibility_min_margin_deg=20.0)
    batched = _plan(Planner(cfg), shifted, state)
    monkeypatch.setattr(planner_module, "SEARCH_BATCH_PAIRS", (1,) * 12)
    sequential = _plan(Planner(cfg), shifted, state)
    assert batched.feasibility.tried > 1
    np.testing.assert_array_equal(batched.poses_world, sequential.poses_world)
    for field in ("feasible", "tried", "pose_reference", "spin_deg", "first_failure", "min_margin_rad"):
        assert getattr(batched.feasibility, field) == getattr(sequential.feasibility, field), field
    np.testing.assert_array_equal(batched.feasibility.q_end, sequential.feasibility.q_end)


def test_selection_conditioned_on_the_initial_distance_uses_the_stats_at_that_distance(scene):
    # stats whose mean at this scene's distance is candidate 3's features, while over all distances it is candidate 0's
    feats = np.stack([g.trajectory_features(c, scene["cup"]) for c in scene["candidates"]])
    d0 = g.initial_distance(scene["moving"], scene["cup"])
    slope = (feats[0] - feats[3]) / 0.1
    stats = g.FeatureStats(mean=feats[0], cov=np.diag([1e-4, 1e-2, 1e-2]), count=10, distance_mean_m=d0 + 0.1,
                           distance_slope=slope, residual_cov=np.diag([1e-4, 1e-2, 1e-2]))
    plain = Planner(PlannerConfig(pour_point_correction=())).plan_candidates(
        "pour", scene["candidates"], scene["moving"], scene["cup"], scene["centre"], lambda _: stats)
    conditioned = Planner(PlannerConfig(selection_distance_conditioned=True, pour_point_correction=())).plan_candidates(
        "pour", scene["candidates"], scene["moving"], scene["cup"], scene["centre"], lambda _: stats)
    assert plain.plan.index == 0 and conditioned.plan.index == 3
    with pytest.raises(g.GeometryError, match="initial-distance fit"):
        Planner(PlannerConfig(selection_distance_conditioned=True)).plan_candidates(
            "pour", scene["candidates"], scene["moving"], scene["cup"], scene["centre"], lambda _: scene["stats"])


def test_the_least_d2_correction_never_raises_d2_and_is_the_thesis_rule_where_that_is_best(scene):
    from lerobot_particle.planning import plan_from_candidates

    cup, stats = scene["cup"], scene["stats"]
    track = scene["candidates"][0]
    feats = g.trajectory_features(track, cup)
    for rel_offset, rot_sd in ((0.4, 1.0), (0.4, 1e-6)):
        # μ_θrel 0.4 rad away; θ_rot loose (1 rad²), or so tight (1e-6 rad²) that turning the bottle costs more than it gains
        st = g.FeatureStats(mean=feats + [0, 0, rel_offset], cov=np.diag([1e-4, rot_sd, 1e-2]), count=10)
        d2 = lambda t: float(g.mahalanobis_sq(g.trajectory_features(t, cup)[None], st.mean, st.cov)[0])  # noqa: B023, E731
        thesis = plan_from_candidates(track[None], cup, st, correct=True)
        least = plan_from_candidates(track[None], cup, st, correct=True, correction_target="least_d2")
        assert d2(least.track) <= min(d2(track), d2(thesis.track)) + 1e-12
        if rot_sd == 1.0:
            np.testing.assert_allclose(least.track, thesis.track)  # the full correction is the best share
        else:
            assert d2(thesis.track) > d2(track)  # the thesis' rule raises D² here; the least-D² one does not
    with pytest.raises(g.GeometryError, match="correction_target"):
        plan_from_candidates(track[None], cup, stats, correction_target="median")
    with pytest.raises(g.GeometryError, match="correction_target"):
        Planner(PlannerConfig(correction_target="median"))


def test_free_spin_executes_the_spin_the_ik_chose(scene):
    """With ``feasibility_free_spin`` the executed displacements are the planned ones up to a
    spin about the bottle's vertical axis: the axis direction follows the plan."""
    arm = get_arm("franka")
    T_tool, _ = tool_pose_and_jacobian(arm, FRANKA_HOME_RAD[None], TOOL)
    state = ArmState(q_rad=FRANKA_HOME_RAD, T_base_tool=T_tool[0])
    offset = T_tool[0, :3, 3] - (scene["moving"].mean(axis=0) + scene["centre"])
    shifted = {**scene, "centre": scene["centre"] + offset}
    fixed = _plan(Planner(PlannerConfig(feasibility_arm="franka", feasibility_max_candidates=1,
                                        feasibility_spins_deg=(0.0,))), shifted, state)
    free = _plan(Planner(PlannerConfig(feasibility_arm="franka", feasibility_max_candidates=1,
                                       feasibility_spins_deg=(0.0,), feasibility_free_spin=True)), shifted, state)
    assert free.poses_world.shape == fixed.poses_world.shape
    up = np.array([0.0, 0.0, 1.0])
    # the bottle's axis (vertical at the first frame) points the same way in both
    np.testing.assert_allclose(free.poses_world[:, :3, :3] @ (fixed.poses_world[0, :3, :3].T @ up),
                               fixed.poses_world[:, :3, :3] @ (fixed.poses_world[0, :3, :3].T @ up), atol=0.03)


def test_the_spin_axis_through_the_tool_point(scene, monkeypatch):
    """``feasibility_spin_axis``: the spins turn about the vertical line through the observed
    tool point ("tool") or the one fitted to the observed cloud ("cloud"); a bad name is refused."""
    arm = get_arm("franka")
    T_tool, _ = tool_pose_and_jacobian(arm, FRANKA_HOME_RAD[None], TOOL)
    state = ArmState(q_rad=FRANKA_HOME_RAD, T_base_tool=T_tool[0])
    offset = T_tool[0, :3, 3] - (scene["moving"].mean(axis=0) + scene["centre"])
    shifted = {**scene, "centre": scene["centre"] + offset}
    seen = []
    follow = Planner._follow_batch
    monkeypatch.setattr(Planner, "_follow_batch", lambda self, paths, **kw: seen.append(np.array(kw["axis_xy"]))
                        or follow(self, paths, **kw))
    for axis in ("tool", "cloud"):
        _plan(Planner(PlannerConfig(feasibility_arm="franka", feasibility_max_candidates=1, feasibility_spin_axis=axis)),
              shifted, state)
    np.testing.assert_allclose(seen[0], T_tool[0, :2, 3])
    fitted, _ = g.vertical_axis_xy(shifted["moving"] + shifted["centre"])
    np.testing.assert_allclose(seen[-1], fitted)
    assert np.linalg.norm(seen[0] - seen[-1]) > 1e-4
    with pytest.raises(g.GeometryError, match="feasibility_spin_axis"):
        Planner(PlannerConfig(feasibility_spin_axis="hand"))


def test_the_pour_point_correction_moves_the_executed_pour_to_the_demonstrations(scene):
    import dataclasses

    goal = np.array([-0.015, 0.0, 0.04])
    stats = dataclasses.replace(scene["stats"], pour_point_mean=goal, pour_point_cov=np.eye(3) * 1e-4)
    cfg = PlannerConfig()  # on by default, for pour
    assert cfg.pour_point_correction == ("pour",)
    res = Planner(cfg).plan_candidates("pour", scene["candidates"], scene["moving"], scene["cup"], scene["centre"],
                                       lambda _: stats)
    # the observed cloud carried by the executed poses (world) pours at the goal
    executed = g.apply_poses(scene["moving"] + scene["centre"], res.poses_world)
    np.testing.assert_allclose(g.pour_point_offset(executed, scene["cup"] + scene["centre"])[0], goal, atol=1e-6)
    plain = _plan(Planner(PlannerConfig(pour_point_correction=())), scene)
    assert plain.plan.index == res.plan.index  # selection is unchanged; only the execution moves
    before = g.pour_point_offset(g.apply_poses(scene["moving"] + scene["centre"], plain.poses_world),
                                 scene["cup"] + scene["centre"])[0]
    assert np.linalg.norm(before - goal) > 0.005
    # labels not named are not corrected (a pick, here over one frame a step as the pour)
    other = Planner(dataclasses.replace(cfg, stage_steps={})).plan_candidates(
        "pick", scene["candidates"], scene["moving"], scene["cup"], scene["centre"], lambda _: stats)
    np.testing.assert_allclose(other.poses_world, plain.poses_world)


def test_the_pour_point_is_read_from_the_observed_cloud_not_its_resampled_points(scene):
    """The opening is a cloud's highest point: the N points the model sees can miss the top of the
    bottle the camera saw. Read from the observed cloud, the executed pour is at the goal for it."""
    import dataclasses

    goal = np.array([0.0, 0.0, 0.04])
    stats = dataclasses.replace(scene["stats"], pour_point_mean=goal, pour_point_cov=np.eye(3) * 1e-4)
    model_cloud = scene["moving"]
    axis_xy, radius = g.vertical_axis_xy(model_cloud)
    a = np.linspace(0.0, 2 * np.pi, 6, endpoint=False)
    top = np.column_stack([axis_xy + 0.8 * radius * np.stack([np.cos(a), np.sin(a)], axis=1),
                           np.full(6, model_cloud[:, 2].max() + 0.02)])
    observed = np.concatenate([model_cloud, top])  # 2 cm more of the bottle than the model's points show

    def planned(observed_cup):
        res = Planner(PlannerConfig()).plan_candidates("pour", scene["candidates"], model_cloud, scene["cup"],
                                                       scene["centre"], lambda _: stats, observed_cup=observed_cup)
        carried = g.apply_poses(observed + scene["centre"], res.poses_world)
        return g.pour_point_offset(carried, scene["cup"] + scene["centre"])[0]

    np.testing.assert_allclose(planned((observed, scene["cup"])), goal, atol=1e-6)
    off = planned(None)  # read from the model's points: the true opening pours past the goal
    assert abs(off[0] - goal[0]) > 0.01


def test_stage_steps_resample_a_label_before_the_retiming(scene):
    """stage_steps: the pick's frames are executed over that many steps (then retimed, never faster
    than the step limits), the pour keeps one frame a step; the path's ends are the same."""
    cfg = PlannerConfig(pour_point_correction=())
    assert cfg.stage_steps == {"pick": 30, "place": 30}
    args = (scene["candidates"], scene["moving"], scene["cup"], scene["centre"], lambda _: scene["stats"])
    fast = Planner(cfg).plan_candidates("pick", *args)
    slow = Planner(PlannerConfig(pour_point_correction=(), stage_steps={})).plan_candidates("pick", *args)
    assert 30 <= len(fast.poses_world) < len(slow.poses_world)
    np.testing.assert_allclose(fast.poses_world[[0, -1]], slow.poses_world[[0, -1]], atol=1e-9)
    step = np.linalg.norm(np.diff(fast.poses_world[:, :3, 3], axis=0), axis=1)
    assert step.max() <= cfg.max_translation_step_m + 1e-9
    pour = Planner(cfg).plan_candidates("pour", *args)
    assert len(pour.poses_world) == len(Planner(PlannerConfig(pour_point_correction=(), stage_steps={})).plan_candidates(
        "pour", *args).poses_world)


def test_the_pour_point_correction_needs_the_statistic(scene):
    import dataclasses

    bare = dict(scene, stats=dataclasses.replace(scene["stats"], pour_point_mean=None, pour_point_cov=None))
    with pytest.raises(g.GeometryError, match="refresh-stats"):
        _plan(Planner(PlannerConfig(pour_point_correction=("pour",))), bare)
    _plan(Planner(PlannerConfig(pour_point_correction=())), bare)  # the thesis' planner needs none


def test_a_start_that_is_not_upright_is_planned_uncorrected_and_says_so(scene, caplog):
    lying = Rotation.from_euler("y", 80, degrees=True).as_matrix()
    centroid = scene["moving"].mean(axis=0)
    tilted = (scene["moving"] - centroid) @ lying.T + centroid
    with caplog.at_level("WARNING", logger="lerobot_particle"):
        res = Planner(PlannerConfig()).plan_candidates("pour", scene["candidates"], tilted, scene["cup"],
                                                       scene["centre"], lambda _: scene["stats"])
    assert res.pour_point.startswith("not corrected: ") and "upright" in res.pour_point
    assert "pour-point correction skipped" in caplog.text
    plain = Planner(PlannerConfig(pour_point_correction=())).plan_candidates(
        "pour", scene["candidates"], tilted, scene["cup"], scene["centre"], lambda _: scene["stats"])
    np.testing.assert_allclose(res.poses_world, plain.poses_world)  # executed as generated
    assert plain.pour_point is None and _plan(Planner(PlannerConfig()), scene).pour_point == "corrected"
