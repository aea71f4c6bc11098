"""The full task's execution (policy/execution.py): the grasp chosen by previewing its pick and pour,
the place retraced when the model's cannot be followed, and the set-down read from the observed bottle."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lerobot_particle.planning import grasp as g
from lerobot_particle.policy import ParticleDiffusionConfig
from lerobot_particle.policy.full_task import LOW_POINTS_PERCENTILE, MAX_SET_DOWN_CORRECTION_M, FullTaskExecution, retrace_place


def _poses(n, seed):
    rng = np.random.default_rng(seed)
    P = np.repeat(np.eye(4)[None], n, axis=0)
    P[:, :3, :3] = Rotation.from_rotvec(rng.normal(scale=0.3, size=(n, 3))).as_matrix()
    P[:, :3, 3] = rng.normal(scale=0.1, size=(n, 3))
    P[0] = np.eye(4)
    return P


def test_retrace_goes_back_along_pick_and_pour_to_the_first_frame():
    lengths = (5, 8, 6)  # each stage's frames; chained, every stage after the first loses its first
    D = _poses(sum(lengths) - 2, 0)
    R = retrace_place(D, lengths)
    ahead = lengths[0] + lengths[1] - 1
    np.testing.assert_array_equal(R[:ahead], D[:ahead])
    assert len(R) == 2 * ahead - 1
    np.testing.assert_array_equal(R[ahead:], D[:ahead - 1][::-1])
    np.testing.assert_array_equal(R[-1], np.eye(4))  # the bottle where it stood


def _execution(low_z_now_m):
    """A full-task execution at the set-down: the plan left the bottle 2 cm over its spot, upright."""
    cfg = ParticleDiffusionConfig(device="cpu", protocol="full")
    ex = FullTaskExecution(cfg, plan_chunk=None, last_plans=lambda: None)
    bottle = g.StandingBottle(np.array([0.4, -0.1, 0.0]), 0.2, 0.036)
    H = g.grasp_pose(bottle, 0.0, True)
    D = np.eye(4)
    D[2, 3] = 0.02
    ex.T_closed, ex.D_end, ex.bottles, ex.low_z = [H], [D], [bottle], [0.004]
    rng = np.random.default_rng(1)
    cloud = np.c_[rng.uniform(0.36, 0.44, 200), rng.uniform(-0.14, -0.06, 200), rng.uniform(0.0, 0.2, 200)]
    cloud[:, 2] += low_z_now_m - np.percentile(cloud[:, 2], LOW_POINTS_PERCENTILE)
    tcp = D @ H
    state = np.r_[tcp[:3, 3], Rotation.from_matrix(tcp[:3, :3]).as_quat()[[3, 0, 1, 2]], np.zeros(7), 0.07]
    return ex, H, ex.set_down_path(0, cloud, state)


def test_the_set_down_lowers_the_hand_to_put_the_bottle_on_the_table():
    _, H, acts = _execution(low_z_now_m=0.024)  # where the plan has it: 2 cm up
    n_down = round(0.8 / 0.1)
    np.testing.assert_allclose(acts[n_down - 1, :3], H[:3, 3] + [0, 0, g.PLACE_HEIGHT_M], atol=1e-6)
    assert (acts[:n_down, 7] == 1.0).all() and (acts[n_down:, 7] == 0.0).all()  # closed, then open
    assert acts[-1, 2] > acts[n_down - 1, 2] + g.RETREAT_UP_M - 1e-6  # and up off the bottle


@pytest.mark.parametrize("slid_m", [0.01, -0.01, 0.1])
def test_a_bottle_that_slid_in_the_fingers_is_set_down_where_it_is_seen(slid_m):
    """Seen lower than planned (it slid down in the grasp), the hand stops higher, and the other
    way round; by at most MAX_SET_DOWN_CORRECTION_M."""
    _, H, acts = _execution(low_z_now_m=0.024 - slid_m)
    n_down = round(0.8 / 0.1)
    shift = min(slid_m, MAX_SET_DOWN_CORRECTION_M)
    assert acts[n_down - 1, 2] == pytest.approx(H[2, 3] + g.PLACE_HEIGHT_M + shift, abs=1e-6)


def test_a_plan_into_the_table_is_raised_onto_it_and_one_above_is_kept():
    from lerobot_particle.policy.full_task import above_table

    bottle = g.StandingBottle(np.array([0.4, -0.1, 0.0]), 0.2, 0.036)
    D = np.repeat(np.eye(4)[None], 3, axis=0)
    D[1, 2, 3] = 0.05  # carried 5 cm up
    D[2, :3, :3] = Rotation.from_euler("x", 0.3).as_matrix()  # tilted about the x axis through the origin
    D[2, :3, 3] = [0.0, 0.0, -0.02]  # and 2 cm into the table
    out = above_table(D, bottle, 0.0)
    np.testing.assert_array_equal(out[:2], D[:2])
    np.testing.assert_array_equal(out[2, :3, :3], D[2, :3, :3])
    a = np.linspace(0.0, 2.0 * np.pi, 400)
    rim = bottle.base_m + 0.036 * np.c_[np.cos(a), np.sin(a), np.zeros_like(a)]
    lowest = (rim @ out[2, :3, :3].T + out[2, :3, 3])[:, 2].min()
    assert lowest == pytest.approx(0.0, abs=2e-4) and out[2, 2, 3] > D[2, 2, 3]


def test_retrace_after_an_earlier_plan_goes_back_along_it_too():
    """The pour and the place planned after the executed pick: the retrace runs back along both."""
    executed = _poses(6, 2)  # the pick, from where the bottle stood (identity)
    lengths = (7, 5)  # pour, place
    D = _poses(sum(lengths) - 1, 3)
    D[0] = executed[-1]
    R = retrace_place(D, lengths, executed)
    np.testing.assert_array_equal(R[:7], D[:7])
    np.testing.assert_array_equal(R[7:13], D[:6][::-1])
    np.testing.assert_array_equal(R[13:], executed[::-1])
    np.testing.assert_array_equal(R[-1], np.eye(4))


def _replanning(feasible_per_call, generator="diffusion", redraws=2, previewed=None):
    """A full-task execution re-planning one scene whose k-th plan call is feasible as
    ``feasible_per_call[k]`` says (call 0: the bottle as seen in the hand)."""
    from types import SimpleNamespace

    import torch

    cfg = ParticleDiffusionConfig(device="cpu", protocol="full", generator=generator, full_task_redraws=redraws,
                                  **({"reference_dataset": "unused"} if generator != "diffusion" else {}))
    calls, last = [], []

    def plan_chunk(batch, chain, **_):
        k = len(calls)
        calls.append(batch[cfg.moving_key].clone())
        last[:] = [SimpleNamespace(stages=(SimpleNamespace(feasibility=SimpleNamespace(feasible=feasible_per_call[k])),))]
        return torch.full((1, 3, 7), float(k))

    ex = FullTaskExecution(cfg, plan_chunk=plan_chunk, last_plans=lambda: list(last))
    ex.first_moving = [np.zeros((5, 3))]
    ex.T_closed = [np.eye(4)]
    if previewed is not None:  # the pour previewed with the grasp, whose pick was executed
        ex.previewed, ex.pick_sources = [previewed], ["preview"]
    state = np.r_[0.1, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0][None]  # the hand moved 10 cm along x since closing
    seen = {cfg.moving_key: torch.ones((1, 5, 3))}
    actions = [plan_chunk(seen, chain=["pour", "place"])[0].numpy()]
    actions, plans = ex._or_other_plans(seen, state, ["pour", "place"], actions, list(last))
    return ex, actions, plans, calls


def test_an_infeasible_pour_tries_the_carried_view_then_draws_again():
    ex, actions, plans, calls = _replanning([False, False, True, True])
    assert len(calls) == 3 and ex.pour_views == ["seen"] and ex.plan_draws == [2]  # the second draw, as seen
    assert actions[0][0, 0] == 2.0 and plans[0].stages[0].feasibility.feasible
    np.testing.assert_allclose(calls[1].numpy(), np.tile([0.1, 0.0, 0.0], (1, 5, 1)), atol=1e-7)  # the first cloud, carried
    ex, _, _, calls = _replanning([False, True])
    assert len(calls) == 2 and ex.pour_views == ["carried"] and ex.plan_draws == [1]


def test_a_pour_that_stays_infeasible_is_drawn_again_at_most_full_task_redraws_times():
    ex, actions, plans, calls = _replanning([False] * 10, redraws=2)
    assert len(calls) == 1 + 1 + 2 * 2 and ex.plan_draws == [1] and actions[0][0, 0] == 0.0  # the first plan kept
    assert not plans[0].stages[0].feasibility.feasible
    _, _, _, calls = _replanning([False] * 10, redraws=0)
    assert len(calls) == 2  # the carried view only
    _, _, _, calls = _replanning([False] * 10, generator="nearest_demonstration")
    assert len(calls) == 2  # the reference's candidates are the same every time: no new draw


def test_the_pour_previewed_with_the_grasp_is_the_last_resort():
    from types import SimpleNamespace

    feasible = SimpleNamespace(stages=(SimpleNamespace(feasibility=SimpleNamespace(feasible=True)),))
    pour = (np.full((3, 7), -1.0), feasible, True)
    ex, actions, plans, calls = _replanning([False] * 10, redraws=2, previewed={"pour": pour})
    assert len(calls) == 6 and ex.pour_views == ["preview"] and actions[0][0, 0] == -1.0 and plans[0] is feasible
    ex, actions, _, _ = _replanning([False, False, True], previewed={"pour": pour})  # a fresh draw comes first
    assert ex.pour_views == ["seen"] and actions[0][0, 0] == 2.0
    ex, _, _, _ = _replanning([False] * 10, previewed={"pour": (pour[0], pour[1], False)})  # nor an infeasible one
    assert ex.pour_views == ["seen"]


def _previewing(feasible_per_call):
    """The Franka at home before a bottle standing 15 cm left of its axis, a cup 15 cm right;
    the preview of its grasp candidates with the k-th plan call feasible as ``feasible_per_call[k]``
    says (per candidate: the pick, then the pour). Every plan lifts the bottle 5 cm."""
    from types import SimpleNamespace

    import torch

    from gym_pour import robots
    from lerobot_particle.planning import get_arm, tool_pose_and_jacobian
    from lerobot_particle.policy.full_task import FULL_TASK_GRASP_PREVIEWS

    cfg = ParticleDiffusionConfig(device="cpu", protocol="full", feasibility_arm="franka")
    q0 = np.array(robots.ROBOTS["franka"].home_rad)
    T0 = tool_pose_and_jacobian(get_arm("franka"), q0[None], np.eye(4))[0][0]
    state = np.r_[T0[:3, 3], Rotation.from_matrix(T0[:3, :3]).as_quat()[[3, 0, 1, 2]], q0, 0.08][None]
    bottle = g.StandingBottle(np.array([0.45, 0.15, 0.0]), 0.2, 0.036)
    a = np.linspace(0.0, 6.0, 40)
    cup = np.c_[0.45 + 0.05 * np.cos(a), -0.15 + 0.05 * np.sin(a), np.linspace(0.0, 0.09, 40)]
    calls, last = [], []

    def plan_chunk(batch, chain, held_points_world, **_):
        k = len(calls)
        calls.append((tuple(chain), batch[cfg.moving_key].clone(), batch["observation.state"].clone(), held_points_world))
        last[:] = [SimpleNamespace(stages=(SimpleNamespace(feasibility=SimpleNamespace(
            feasible=feasible_per_call[k], q_end=q0 + 0.01 * (k + 1))),))]
        lift = np.zeros((1, 3, 7), dtype=np.float32)
        lift[..., 3] = 1.0
        lift[0, -1, 2] = 0.05
        return torch.as_tensor(lift)

    ex = FullTaskExecution(cfg, plan_chunk=plan_chunk, last_plans=lambda: list(last))
    ex.bottles = [bottle]
    found, _ = g.grasp_candidates(bottle, cup, "side", ex.dt_s, T0, ex._reachable(q0, T0), limit=FULL_TASK_GRASP_PREVIEWS)
    assert len(found) >= 3
    standing = torch.as_tensor(bottle.body_points_m[None], dtype=torch.float32)
    chosen = ex._preview_pours({cfg.moving_key: standing, cfg.target_key: torch.as_tensor(cup[None])}, state, [found])
    return chosen[0], found, calls, bottle, q0


def test_the_grasp_is_the_first_candidate_whose_pick_and_pour_the_arm_can_follow():
    chosen, found, calls, bottle, q0 = _previewing([True, False, True, True])
    assert chosen.yaw_rad == found[1].yaw_rad
    np.testing.assert_allclose([y for y, _ in chosen.previews], np.degrees([c.yaw_rad for c in found[:2]]))
    assert [ok for _, ok in chosen.previews] == [False, True] and len(calls) == 4
    assert [c[0] for c in calls] == [("pick",), ("pour", "place")] * 2
    (_, m_pick, s_pick, h_pick), (_, m_pour, s_pour, h_pour) = calls[2], calls[3]
    # the pick starts with the hand at the candidate's grasp; the pour where the pick left hand, joints and bottle
    np.testing.assert_allclose(s_pick[0, :3].numpy(), found[1].T_world_tcp[:3, 3], atol=1e-6)
    np.testing.assert_allclose(s_pour[0, :3].numpy(), found[1].T_world_tcp[:3, 3] + [0, 0, 0.05], atol=1e-6)
    np.testing.assert_allclose(s_pour[0, 7:14].numpy(), q0 + 0.03, atol=1e-6)  # the q_end of the pick (call 2)
    np.testing.assert_allclose(m_pour.numpy(), m_pick.numpy() + [0, 0, 0.05], atol=1e-6)
    np.testing.assert_allclose(h_pick[0], bottle.body_points_m)
    np.testing.assert_allclose(h_pour[0], bottle.body_points_m + [0, 0, 0.05])


def test_with_no_candidate_feasible_the_preferred_grasp_is_kept():
    from lerobot_particle.policy.full_task import FULL_TASK_GRASP_PREVIEWS

    chosen, found, calls, _, _ = _previewing([True, False] * 8)
    assert chosen.yaw_rad == found[0].yaw_rad
    assert [ok for _, ok in chosen.previews] == [False] * min(FULL_TASK_GRASP_PREVIEWS, len(found))
    assert len(calls) == 2 * len(chosen.previews)
