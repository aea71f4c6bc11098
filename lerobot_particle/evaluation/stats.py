"""Uncertainty of success rates: 95 % Wilson score intervals and a conservative comparison.

A grid cell has 4 trials and a whole grid about 90 executed ones, so a rate alone says little:
4/4 and 2/4 are both consistent with a true rate of 60 %. Every rate the reports and the
results page show carries its interval, and two rates are called different only where their
intervals do not overlap.
"""

from __future__ import annotations

import math

from .errors import EvaluationError

#: The standard normal quantile for a two-sided 95 % interval.
Z95 = 1.959963984540054


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval (Wilson 1927) of ``successes`` out of ``n`` Bernoulli trials.

    Unlike the normal approximation p ± z·sqrt(p(1-p)/n) it stays inside [0, 1] and is not
    degenerate at 0/n or n/n. ``n == 0``: the rate is undefined, ``(nan, nan)``.
    """
    if isinstance(successes, bool) or isinstance(n, bool) or int(successes) != successes or int(n) != n:
        raise EvaluationError(f"wilson_interval: counts must be integers, got successes={successes!r}, n={n!r}")
    if n < 0 or not 0 <= successes <= max(n, 0):
        raise EvaluationError(f"wilson_interval: need 0 <= successes <= n, got successes={successes}, n={n}")
    if n == 0:
        return math.nan, math.nan
    p = successes / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / denom
    # exact bounds at 0/n and n/n (the formula gives them up to rounding)
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return lo, hi


def intervals_overlap(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Whether two intervals ``(lo, hi)`` share a point. Undefined (nan) intervals overlap
    everything: nothing can be told apart from an empty sample."""
    if any(math.isnan(x) for x in (*a, *b)):
        return True
    return a[0] <= b[1] and b[0] <= a[1]


def compare_rates(k_a: int, n_a: int, k_b: int, n_b: int) -> str:
    """``"higher"`` or ``"lower"`` (rate a against rate b) where their 95 % Wilson intervals do not
    overlap, ``"no clear difference"`` where they do, ``"not comparable"`` where either has no trials.

    Non-overlap of two 95 % intervals is a conservative test (it calls fewer differences than a
    two-sample test at the 5 % level would): a difference it reports is a real one.
    """
    if n_a == 0 or n_b == 0:
        return "not comparable"
    a, b = wilson_interval(k_a, n_a), wilson_interval(k_b, n_b)
    if intervals_overlap(a, b):
        return "no clear difference"
    return "higher" if k_a / n_a > k_b / n_b else "lower"


def format_rate(successes: int, n: int) -> str:
    """``"71.4 % [35.9–91.8]"``: the rate in percent and its 95 % Wilson interval; ``"–"`` for n = 0."""
    if n == 0:
        return "–"
    lo, hi = wilson_interval(successes, n)
    return f"{100 * successes / n:.1f} % [{100 * lo:.1f}–{100 * hi:.1f}]"
