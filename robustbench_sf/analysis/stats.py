"""Intervals and paired tests for success rates."""
from __future__ import annotations

import math

import numpy as np
from scipy.stats import binom


def wilson(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score 95 % interval of a binomial proportion."""
    if n == 0:
        return (float("nan"), float("nan"))
    p = successes / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value from the discordant pair counts b (A ok, B not) and c."""
    n = b + c
    if n == 0:
        return 1.0
    return float(min(1.0, 2 * binom.cdf(min(b, c), n, 0.5)))


def mcnemar_mid_p(b: int, c: int) -> float:
    """Two-sided mid-p McNemar value: the exact p less the probability of the observed table
    (Fagerland, Lydersen and Laake, BMC Med Res Methodol 2013;13:91, who recommend it over the exact
    test, whose level is far below alpha at small discordant counts)."""
    n = b + c
    if n == 0:
        return 1.0
    k = min(b, c)
    return float(min(1.0, 2 * binom.cdf(k, n, 0.5) - binom.pmf(k, n, 0.5)))


def _tango_z(b, c, n, delta):
    """Tango's score statistic for H0: p(A only) - p(B only) = ``delta`` (arrays broadcast), with the
    nuisance p(B only) at its maximum-likelihood value under H0 (Tango 1998, Stat Med 17:891)."""
    a_coef = 2.0 * n
    b_coef = -b - c + (2.0 * n - b + c) * delta
    c_coef = -c * delta * (1.0 - delta)
    q21 = (np.sqrt(np.maximum(b_coef * b_coef - 4.0 * a_coef * c_coef, 0.0)) - b_coef) / (2.0 * a_coef)
    var = n * (2.0 * q21 + delta * (1.0 - delta))
    num = b - c - n * delta
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(var > 0, num / np.sqrt(np.where(var > 0, var, 1.0)), np.sign(num) * np.inf)
    return np.where(num == 0, 0.0, z)


def tango_interval(only_a, only_b, n, z: float = 1.959964, iterations: int = 60):
    """Tango's asymptotic score interval for a paired difference of proportions, (lo, hi) as
    fractions; ``only_a``, ``only_b`` (discordant counts) and ``n`` (pairs) may be arrays.

    The set of differences the score test does not reject, found by bisection on each side of the
    estimate (the statistic decreases in delta). Unlike Newcombe's hybrid, it does not collapse to a
    point when there are no discordant pairs: with 0/0 of 60 pairs it is about +-6 points. Its
    exact coverage at n = 60 is checked by ``exact_coverage`` (tests/test_stats.py)."""
    b, c, n = (np.asarray(x, dtype=float) for x in (only_a, only_b, n))
    est = np.where(n > 0, (b - c) / np.where(n > 0, n, 1.0), 0.0)

    def root(lo, hi, target):
        # Z(lo) > target >= Z(hi) is kept: returns the crossing of the decreasing Z with target.
        for _ in range(iterations):
            mid = (lo + hi) / 2
            above = _tango_z(b, c, n, mid) > target
            lo, hi = np.where(above, mid, lo), np.where(above, hi, mid)
        return (lo + hi) / 2

    lower = root(np.full_like(est, -1.0), est, z)
    upper = root(est, np.full_like(est, 1.0), -z)
    return lower, upper


def paired_difference(both: int, only_a: int, only_b: int, neither: int, z: float = 1.959964) -> dict:
    """Difference of two paired success rates, A minus B, on the same episodes, with Tango's score
    interval (``tango_interval``; Fagerland, Lydersen and Laake, Stat Med 2014;33:2850 recommend it for
    paired proportions). It agrees with McNemar's test: it excludes 0 exactly when the asymptotic
    McNemar test rejects at the same level. Returns {"diff", "lo", "hi"} as fractions."""
    n = both + only_a + only_b + neither
    if n == 0:
        return {"diff": float("nan"), "lo": float("nan"), "hi": float("nan")}
    lo, hi = tango_interval(only_a, only_b, n, z)
    return {"diff": (only_a - only_b) / n, "lo": float(max(-1.0, lo)), "hi": float(min(1.0, hi))}


def exact_coverage(n: int, p_a_only: float, p_b_only: float, z: float = 1.959964) -> float:
    """Exact coverage of ``tango_interval`` for ``n`` pairs when a pair is "A only" with probability
    ``p_a_only`` and "B only" with ``p_b_only``: the sum, over every possible (A only, B only) count,
    of its multinomial probability where the interval holds the true difference."""
    from scipy.stats import multinomial

    b, c = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    ok = b + c <= n
    b, c = b[ok], c[ok]
    probs = multinomial.pmf(np.stack([b, c, n - b - c], axis=1), n, [p_a_only, p_b_only, 1 - p_a_only - p_b_only])
    lo, hi = tango_interval(b, c, np.full(b.shape, n), z)
    true = p_a_only - p_b_only
    return float(probs[(lo <= true + 1e-9) & (true - 1e-9 <= hi)].sum())


def holm(pvalues: list[float]) -> list[float]:
    """Holm's step-down adjusted p-values (family-wise error across one table's conditions), in the
    order given."""
    m = len(pvalues)
    order = sorted(range(m), key=lambda i: pvalues[i])
    out, running = [0.0] * m, 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * pvalues[i]))
        out[i] = running
    return out
