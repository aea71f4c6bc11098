"""95 % Wilson score intervals and the comparison of two rates."""

import math

import pytest

from lerobot_particle.evaluation.errors import EvaluationError
from lerobot_particle.evaluation.stats import compare_rates, format_rate, intervals_overlap, wilson_interval

# Newcombe (1998), "Two-sided confidence intervals for the single proportion", Stat. Med. 17,
# Table I, method 3 (Wilson score, no continuity correction), to 4 decimals.
NEWCOMBE = [((81, 263), (0.2553, 0.3662)), ((15, 148), (0.0624, 0.1605)), ((0, 20), (0.0, 0.1611)),
            ((1, 29), (0.0061, 0.1718))]


@pytest.mark.parametrize(("counts", "expected"), NEWCOMBE)
def test_wilson_interval_matches_the_published_values(counts, expected):
    lo, hi = wilson_interval(*counts)
    assert (round(lo, 4), round(hi, 4)) == expected


def test_wilson_interval_agrees_with_scipy():
    from scipy.stats import binomtest

    for n in (1, 4, 7, 8, 22, 77, 96):
        for k in range(n + 1):
            ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
            lo, hi = wilson_interval(k, n)
            assert math.isclose(lo, ci.low, abs_tol=1e-12) and math.isclose(hi, ci.high, abs_tol=1e-12), (k, n)


def test_wilson_interval_edges():
    assert wilson_interval(0, 4)[0] == 0.0 and wilson_interval(4, 4)[1] == 1.0
    lo, hi = wilson_interval(4, 4)
    assert 0.45 < lo < 0.55  # 4/4 is consistent with a true rate of one half
    assert all(math.isnan(x) for x in wilson_interval(0, 0))
    lo, hi = wilson_interval(5, 7)
    assert lo < 5 / 7 < hi


@pytest.mark.parametrize(("k", "n"), [(5, 4), (-1, 4), (1, -1), (1.5, 4), (True, 4)])
def test_wilson_interval_rejects_bad_counts(k, n):
    with pytest.raises(EvaluationError, match="wilson_interval"):
        wilson_interval(k, n)
    assert issubclass(EvaluationError, ValueError)


def test_intervals_overlap():
    assert intervals_overlap((0.1, 0.5), (0.5, 0.9))
    assert not intervals_overlap((0.1, 0.4), (0.5, 0.9))
    assert not intervals_overlap((0.5, 0.9), (0.1, 0.4))
    assert intervals_overlap((math.nan, math.nan), (0.1, 0.2))


def test_compare_rates_calls_a_difference_only_where_the_intervals_say_so():
    assert compare_rates(13, 22, 0, 16) == "higher"  # 59 % vs 0 %: the intervals are apart
    assert compare_rates(0, 16, 13, 22) == "lower"
    assert compare_rates(6, 7, 5, 7) == "no clear difference"
    assert compare_rates(1, 5, 5, 7) == "no clear difference"  # 20 % vs 71 % on a handful of trials
    assert compare_rates(3, 4, 0, 0) == "not comparable"


def test_format_rate():
    assert format_rate(5, 7) == "71.4 % [35.9–91.8]"
    assert format_rate(0, 0) == "–"
