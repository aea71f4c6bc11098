"""The fill level and the amount asked: the reset options, the grading of the amount,
and the scripted human who stops pouring once the amount asked has left the bottle."""

import gymnasium as gym
import numpy as np
import pytest

import gym_pour  # noqa: F401
from gym_pour import PourEnvError, grading, scene, tasks
from gym_pour.human import plan_human_demo


def _grains(in_cup, spilled, total, in_bottle=None):
    in_bottle = total - in_cup - spilled if in_bottle is None else in_bottle
    return {"in_cup": in_cup, "in_bottle": in_bottle, "spilled": spilled, "total": total}


@pytest.mark.parametrize("in_cup, spilled, share, outcome", [
    (50, 0, 0.5, "met"), (59, 0, 0.5, "met"), (61, 0, 0.5, "over"), (39, 0, 0.5, "under"),
    (40, 0, 0.5, "met"), (100, 0, 1.0, "met"), (89, 0, 1.0, "under"), (50, 10, 0.5, "spilled"),
    (50, 9, 0.5, "met"),
])
def test_the_amount_is_met_within_a_tenth_of_the_content_with_under_a_tenth_spilled(in_cup, spilled, share, outcome):
    a = grading.amount_grade(_grains(in_cup, spilled, 100), share)
    assert a["outcome"] == outcome
    assert a["requested_grains"] == pytest.approx(100 * share)
    assert a["error_grains"] == pytest.approx(in_cup - 100 * share)
    assert a["error_share"] == pytest.approx((in_cup - 100 * share) / 100)


def test_fill_is_the_share_of_the_bottles_capacity():
    cap = scene.grain_capacity(scene.bottle_spec("original"))
    assert tasks.grains_for_fill(1.0, "original") == cap
    assert tasks.grains_for_fill(0.5, "original") == round(cap / 2)
    assert tasks.grains_for_fill(0.2, "tall") == round(0.2 * scene.grain_capacity(scene.bottle_spec("tall")))
    assert tasks.fill_of(cap, "original") == 1.0
    opts = tasks.merge_options({"bottle": "original", "n_grains": 60, "fill": None, "pour_amount": 1.0},
                               {"fill": 0.5})
    assert opts["n_grains"] == round(cap / 2) and opts["fill"] == 0.5
    # a count for one episode replaces the env's fill level
    opts = tasks.merge_options({"bottle": "original", "n_grains": 60, "fill": 0.5, "pour_amount": 1.0}, {"n_grains": 30})
    assert opts["n_grains"] == 30 and opts["fill"] is None


@pytest.mark.parametrize("options, match", [
    ({"fill": 0.05}, "fill=0.05"), ({"fill": 1.5}, "fill=1.5"), ({"fill": "half"}, "fill='half'"),
    ({"pour_amount": 1.5}, "pour_amount=1.5"), ({"pour_amount": 0.0}, "pour_amount=0.0"),
    ({"fill": 0.5, "n_grains": 30}, "give one"),
])
def test_a_fill_or_amount_outside_the_range_is_a_one_line_error(options, match):
    with pytest.raises(PourEnvError, match=match) as err:
        tasks.merge_options({"bottle": "original", "n_grains": 60, "fill": None, "pour_amount": 1.0}, options)
    assert "\n" not in str(err.value)


def test_the_env_refuses_both_a_fill_and_a_count():
    with pytest.raises(PourEnvError, match="give one"):
        gym.make("gym_pour/PourHuman-v0", fill=0.5, n_grains=30)


def test_a_full_pour_plans_the_demonstration_it_always_did():
    """pour_amount 1 (the default): the poses the demonstrator planned before the amount existed
    (known answers: every 1000th sample at 55bb4d1), nothing stopped."""
    args = ([0.32, 0.2, 0.0], [0.52, -0.2, 0.0], scene.bottle_spec("original"), scene.cup_spec("original"))
    a = plan_human_demo(*args, np.random.default_rng(3))
    assert len(a.positions_m) == 3628
    np.testing.assert_allclose(a.positions_m[::1000], [[0.32, 0.2, 0.0], [0.429786, -0.046268, 0.031104],
                                                       [0.461949, -0.079809, 0.293114], [0.340297, 0.148922, 0.060862]],
                               atol=2e-6)
    np.testing.assert_allclose(a.quats_wxyz[::1000], [[1.0, 0.0, 0.0, 0.0], [0.998954, 0.032776, 0.017495, -0.026639],
                                                      [0.317764, 0.824389, 0.46811, -0.016787],
                                                      [0.999905, 0.010768, 0.005474, -0.006684]], atol=2e-6)
    assert a.stopped_at_s is None and a.can_stop_pouring(a.pour_window_s[0])
    assert not a.can_stop_pouring(a.pour_window_s[1])  # the hold is over: the human tilts back anyway


def test_a_stopped_pour_keeps_the_path_so_far_and_tilts_back_about_the_opening():
    args = ([0.32, 0.2, 0.0], [0.52, -0.2, 0.0], scene.bottle_spec("original"), scene.cup_spec("original"))
    demo = plan_human_demo(*args, np.random.default_rng(3))
    t = demo.pour_window_s[1] - 0.2  # during the hold, fully tilted
    stopped = demo.stop_pouring(t)
    i = int(round(t / demo.dt_s))
    np.testing.assert_array_equal(stopped.positions_m[:i + 1], demo.positions_m[:i + 1])
    assert stopped.phase_times_s["pour"][1] == pytest.approx(t) and stopped.stopped_at_s == pytest.approx(t)
    # the quick cut and the slow turn back are about the opening: it stays where it was, then the place follows
    from gym_pour.human import STOP_CUT_RAD, STOP_CUT_S, STOP_TILT_BACK_S, STOP_TILT_RAD

    k = i + int(STOP_CUT_S / demo.dt_s)
    assert stopped.tilt_rad[k] == pytest.approx(demo.tilt_rad[i] - STOP_CUT_RAD, abs=0.02)
    j = i + int((STOP_CUT_S + STOP_TILT_BACK_S) / demo.dt_s) - 1
    assert stopped.tilt_rad[j] == pytest.approx(STOP_TILT_RAD, abs=0.02)
    top = np.array([0.0, 0.0, scene.bottle_spec("original").height_m])

    def opening(d, k):
        from scipy.spatial.transform import Rotation

        return d.positions_m[k] + Rotation.from_quat(d.quats_wxyz[k], scalar_first=True).apply(top)
    assert np.linalg.norm(opening(stopped, j) - opening(stopped, i)) < 0.01  # tremor only
    assert stopped.tilt_rad[j] < demo.tilt_rad[i] - np.radians(60)
    assert stopped.positions_m[-1][2] == pytest.approx(demo.positions_m[-1][2], abs=1e-6)  # set down on the table
    with pytest.raises(ValueError, match="cannot stop"):
        stopped.stop_pouring(t + 0.1)


def test_the_human_asked_for_half_pours_part_of_the_bottle():
    """A real episode: a fifth-full bottle (38 grains), half of it asked. The human stops short."""
    env = gym.make("gym_pour/PourHuman-v0", fill=0.2, pour_amount=0.5, image_size=(24, 32))
    obs, info = env.reset(seed=1, options={"configuration": "A1->C1"})
    assert info["fill"] == pytest.approx(38 / scene.grain_capacity(scene.bottle_spec("original")))
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(env.action_space.sample())
        done = term or trunc
    env.close()
    assert info["sim_fault"] == ""
    a = info["amount"]
    assert env.unwrapped._driver.demo.stopped_at_s is not None
    assert a["requested_grains"] == pytest.approx(19.0) and 0 < a["in_cup"] < 38
    assert set(a) == {"requested_share", "requested_grains", "in_cup", "error_grains", "error_share", "outcome"}


def test_the_solver_iterations_grow_with_the_grains_above_the_default_count():
    from gym_pour.sim import SOLVER_ITERATIONS, solver_iterations

    assert solver_iterations(10) == solver_iterations(scene.DEFAULT_N_GRAINS) == SOLVER_ITERATIONS == 50
    assert solver_iterations(189) == 158
    env = gym.make("gym_pour/PourHuman-v0", fill=1.0, image_size=(24, 32))
    env.reset(seed=0)
    assert env.unwrapped._sim.model.opt.iterations == 158
    env.close()


def test_the_cup_depth_camera_looks_down_into_the_cup():
    """cup_depth=True: the depth frames of the camera above the cup, its calibration and the request."""
    env = gym.make("gym_pour/PourHuman-v0", fill=0.5, pour_amount=0.25, cup_depth=True, image_size=(24, 32))
    obs, info = env.reset(seed=0, options={"configuration": "A1->C1"})
    assert env.observation_space.contains(obs)
    depth, cam = obs["cup_depth"], obs["cup_depth_camera"]
    assert depth.shape == (120, 160) and depth.dtype == np.float32 and cam.shape == (25,)
    T = cam[9:].reshape(4, 4)
    from gym_pour.cameras import CUP_CAMERA_BACK_M, CUP_CAMERA_HEIGHT_M

    cup, bottle = np.array(info["placement"]["cup_xy_m"]), np.array(info["placement"]["bottle_xy_m"])
    away = (cup - bottle) / np.linalg.norm(cup - bottle)
    np.testing.assert_allclose(T[:2, 3], cup + CUP_CAMERA_BACK_M * away, atol=1e-5)  # behind the cup, away from the bottle
    assert T[2, 3] == pytest.approx(CUP_CAMERA_HEIGHT_M)
    to_cup = np.array([*cup, 0.02]) - T[:3, 3]
    np.testing.assert_allclose(T[:3, 2], to_cup / np.linalg.norm(to_cup), atol=1e-5)  # the optical axis into the cup
    # the centre pixel sees the cup's floor
    floor = np.array([*cup, scene.cup_spec("original").wall_m])
    assert depth[60, 80] == pytest.approx(float((floor - T[:3, 3]) @ T[:3, 2]), abs=0.01)
    np.testing.assert_allclose(obs["pour_request"], [info["fill"], 0.25, 94], rtol=1e-6)
    env.close()
