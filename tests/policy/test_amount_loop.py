"""The closed loop on the amount asked (policy/amount.py): the request, its range, and the watch's
verdicts on depth frames with known contents."""

import math

import numpy as np
import pytest
import torch

from lerobot_particle.policy.amount import REQUEST_KEY, AmountLoopConfig, CupWatch, PourRequest, grains_under, pour_requests
from lerobot_particle.policy.errors import ParticlePolicyError

FLOOR_Z, RIM_Z, R_IN, R_OUT = 0.006, 0.09, 0.05, 0.056


def _cup_cloud(n=64):
    a = np.linspace(-np.pi / 2, np.pi / 2, n // 4)
    return np.array([[R_OUT * np.cos(t), R_OUT * np.sin(t), h] for t in a for h in np.linspace(0.0, RIM_Z, 4)])


def _frame(layer_m=0.0, side=0.12, step=0.002):
    g = np.arange(-side / 2, side / 2, step)
    x, y = np.meshgrid(g, g)
    r = np.hypot(x, y)
    z = np.where(r < R_IN, FLOOR_Z + layer_m, np.where(r < R_OUT, RIM_Z, 0.0))
    return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)


def _layer_for(grains, config):
    """The layer height (m) whose volume the watch reads as ``grains``."""
    area = math.pi * (R_IN - 0.001) ** 2  # about the floor the watch finds
    lo, hi = 0.0, 1e-3  # m³: the volume the watch reads as ``grains`` (its map rises), by bisection
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if grains_under(mid, config) < grains else (lo, mid)
    return lo / area


def test_requests_are_read_and_checked():
    batch = {REQUEST_KEY: torch.tensor([[0.5, 0.25, 94.0], [1.0, 1.0, 189.0]])}
    a, b = pour_requests(batch, 2)
    assert a == PourRequest(0.5, 0.25, 94.0) and a.grains == pytest.approx(23.5) and b.share == 1.0
    assert pour_requests({}, 2) is None
    for row, match in (([0.05, 0.5, 9.0], "fill level 0.05 is outside"), ([0.5, 1.5, 94.0], "share to pour 1.5"),
                       ([0.5, 0.5, 0.0], "content")):
        with pytest.raises(ParticlePolicyError, match=match) as err:
            pour_requests({REQUEST_KEY: torch.tensor([row])}, 1)
        assert "\n" not in str(err.value)
    with pytest.raises(ParticlePolicyError, match=r"expected \(2, 3\)"):
        pour_requests({REQUEST_KEY: torch.zeros(1, 3)}, 2)


def test_the_watch_pours_holds_while_the_stream_is_steady_and_stops_at_the_request():
    config = AmountLoopConfig(amount_anticipation_s=0.0)
    watch = CupWatch(PourRequest(0.5, 0.9, 100.0), _cup_cloud(), _frame(), config)
    assert watch.observe(_frame(), 0.1) == "pour" and watch.grains == pytest.approx(0.0, abs=0.5)
    # 5 grains in 0.1 s is 50 grains/s: above 0.3 x 100 per second, a steady stream
    assert watch.observe(_frame(_layer_for(5, config)), 0.2) == "hold"
    assert watch.grains == pytest.approx(5, rel=0.1)
    # 3 more in 0.3 s, 10 a second: above a third of the steady stream, it holds on
    assert watch.observe(_frame(_layer_for(8, config)), 0.5) == "hold"
    assert watch.observe(_frame(_layer_for(8.5, config)), 0.8) == "pour"  # the stream thinned: tilt on
    # 40 grains in 0.3 s, 133 a second: above the content per second, a strong stream: ease the tilt
    assert watch.observe(_frame(_layer_for(48.5, config)), 1.1) == "back"
    assert watch.observe(_frame(_layer_for(95, config)), 1.2) == "stop"
    assert watch.observe(_frame(), 0.7) == "stop"  # once stopped, it stays stopped


def test_the_watch_anticipates_the_stream():
    config = AmountLoopConfig(amount_anticipation_s=0.3)
    watch = CupWatch(PourRequest(0.5, 0.5, 100.0), _cup_cloud(), _frame(), config)
    watch.observe(_frame(), 0.0)
    # 40 grains now, coming at 100 a second: 40 + 0.3 x 100 = 70 >= 50
    assert watch.observe(_frame(_layer_for(40, config)), 0.4) == "stop"


def test_the_watch_stops_ahead_by_what_comes_after_the_turn_back_once_a_stream_flowed():
    def watch(share):
        w = CupWatch(PourRequest(0.5, 0.08, 100.0), _cup_cloud(), _frame(),
                     AmountLoopConfig(amount_anticipation_s=0.0, amount_after_stop_share=share, amount_after_stop_remaining_share=0.0,
                                      amount_finish_s=0.0))
        w.observe(_frame(), 0.1)
        return w
    config = AmountLoopConfig()
    # asked for 8 of 100 grains, 10 still come after the stop: but only once a stream flowed. A trickle
    # (4 grains in 0.3 s, below 0.3 x 100 per second) brings none, so the watch pours on
    trickle = watch(0.1)
    assert trickle.observe(_frame(_layer_for(1, config)), 1.0) == "pour"
    assert trickle.observe(_frame(_layer_for(5, config)), 1.3) == "pour" and not trickle.stream_seen
    # a stream (5 grains in 0.1 s): 5 + 10 >= 8, the pour ends before the cup holds the request
    stream = watch(0.1)
    assert stream.observe(_frame(_layer_for(5, config)), 0.2) == "stop" and stream.stream_seen
    # without the share it holds the tilt until the cup holds the request
    assert watch(0.0).observe(_frame(_layer_for(5, config)), 0.2) == "hold"


def test_what_comes_after_the_stop_grows_with_what_is_still_in_the_bottle():
    """amount_after_stop_remaining_share (the default): a share of the content less the grains seen."""
    def verdict(grains, content=100.0, share=0.5, t=1.1):
        config = AmountLoopConfig(amount_anticipation_s=0.0, amount_after_stop_remaining_share=0.2, amount_finish_s=0.0)
        w = CupWatch(PourRequest(0.5, share, content), _cup_cloud(), _frame(), config)
        w.observe(_frame(), 0.1)
        return w.observe(_frame(_layer_for(grains, config)), t), w
    # asked for 50 of 100, a stream of 35-40 a second (steady: above 0.3 x the content, below all of it):
    # 40 seen + 0.2 x (100 - 40) = 52 >= 50, the pour ends; 35 + 13 = 48, it holds
    (stop, w), (hold, _) = verdict(40.0), verdict(35.0)
    assert stop == "stop" and hold == "hold" and w.stream_seen
    # the same 40 seen of a bottle twice as full (asked for 100 of 200): 40 + 32 < 100, it pours on (holding)
    assert verdict(40.0, content=200.0, t=0.4)[0] == "hold"
    # the default: the share of what remains, none of the content
    assert AmountLoopConfig().amount_after_stop_share == 0.0 and AmountLoopConfig().amount_after_stop_remaining_share > 0


def test_the_watch_slows_the_stream_as_the_cup_nears_the_request():
    """amount_finish_s: the stream may bring at most what remains within that long. Asked for 50 of 100
    grains, 35 in the cup, 4.5 more in 0.3 s (15 a second, below the content-based steady stream of 30):
    with 1 s to finish (10.5 remain: at most 10.5 a second) the plan holds its tilt, without it pours on;
    7.5 more (25 a second, above twice the 7.5 that remain) eases the tilt. Never below FINISH_MIN_FLOW_SHARE
    of the content per second."""
    from lerobot_particle.policy.amount import FINISH_MIN_FLOW_SHARE

    def verdict(finish_s, more, grains=35.0):
        config = AmountLoopConfig(amount_anticipation_s=0.0, amount_after_stop_share=0.0, amount_finish_s=finish_s)
        w = CupWatch(PourRequest(0.5, 0.5, 100.0), _cup_cloud(), _frame(), config)
        w.observe(_frame(_layer_for(grains, config)), 1.0)
        return w.observe(_frame(_layer_for(grains + more, config)), 1.3)
    assert verdict(0.0, 4.5) == "pour" and verdict(1.0, 4.5) == "hold" and verdict(1.0, 7.5) == "back"
    assert verdict(1.0, 1.5) == "pour"  # 5 a second, 13.5 remain: nothing to slow
    # 48 of 50: 2 remain, but a stream of 3.3 a second (under the floor of 5) is not held
    assert verdict(1.0, 1.0, grains=47.0) == "pour" and FINISH_MIN_FLOW_SHARE * 100.0 > 2.0 / 1.0


def test_the_watch_reads_the_calibration_and_the_packing_form_where_it_is_empty():
    v = 4 / 3 * math.pi * 0.005 ** 3
    calibrated = AmountLoopConfig(amount_calibration_grain_volumes=(50.0, 100.0), amount_calibration_grains=(25.0, 75.0))
    assert grains_under(75 * v, calibrated) == pytest.approx(50.0)
    packed = AmountLoopConfig(amount_calibration_grain_volumes=(), amount_calibration_grains=(), amount_packing=0.5,
                              amount_packing_slope=0.0)
    packed.check_amount_loop()
    assert grains_under(75 * v, packed) == pytest.approx(37.5)


def test_bad_amount_settings_are_refused():
    with pytest.raises(ParticlePolicyError, match="amount_after_stop_share"):
        AmountLoopConfig(amount_after_stop_share=-0.1).check_amount_loop()
    with pytest.raises(ParticlePolicyError, match="amount_after_stop_remaining_share"):
        AmountLoopConfig(amount_after_stop_remaining_share=1.0).check_amount_loop()
    with pytest.raises(ParticlePolicyError, match="amount_packing"):
        AmountLoopConfig(amount_packing=0.0).check_amount_loop()
    with pytest.raises(ParticlePolicyError, match="amount_calibration_grain_volumes / amount_calibration_grains: .*as many"):
        AmountLoopConfig(amount_calibration_grains=(1.0,)).check_amount_loop()
    with pytest.raises(ParticlePolicyError, match="amount_finish_s"):
        AmountLoopConfig(amount_finish_s=-1.0).check_amount_loop()
    with pytest.raises(ParticlePolicyError, match="amount_cut_deg"):
        AmountLoopConfig(amount_cut_deg=0.0).check_amount_loop()


def test_the_quick_turn_back_turns_about_the_hand_when_asked():
    """amount_cut_about="hand": the pivot is where the hand holds the bottle, its distance down the axis
    from the opening (a 20 cm bottle held 8.5 cm above its base: 11.5 cm); "opening": 0."""
    from lerobot_particle.policy import ParticleDiffusionConfig
    from lerobot_particle.policy.execution import PlanExecution

    a = np.linspace(-np.pi / 2, np.pi / 2, 12)
    bottle = np.array([[0.3 + 0.03 * np.cos(t), 0.2 + 0.03 * np.sin(t), z] for t in a for z in np.linspace(0.0, 0.2, 9)])
    state = np.concatenate([[0.3, 0.2, 0.085], [1.0, 0.0, 0.0, 0.0], np.zeros(7)])
    batch = {REQUEST_KEY: torch.tensor([[0.5, 0.5, 94.0]]), "observation.state": torch.tensor(state[None], dtype=torch.float32)}
    pivots = {}
    for about in ("opening", "hand", "hand_past_horizontal"):
        cfg = ParticleDiffusionConfig(device="cpu", amount_cut_about=about)
        batch.update({cfg.moving_key: torch.tensor(bottle[None]), cfg.target_key: torch.tensor(_cup_cloud()[None])})
        execution = PlanExecution(cfg, plan_chunk=None, last_plans=None)
        execution._first_depth = [_frame()]
        assert execution._start_watches(batch)[0] is not None
        pivots[about] = execution._cut_pivots[0]
    assert pivots["opening"] == 0.0 and pivots["hand"] == pytest.approx(0.115, abs=0.01)
    assert pivots["hand_past_horizontal"] == pivots["hand"]  # used where the bottle is tilted past horizontal
    with pytest.raises(ParticlePolicyError, match="amount_cut_about"):
        AmountLoopConfig(amount_cut_about="elbow").check_amount_loop()
