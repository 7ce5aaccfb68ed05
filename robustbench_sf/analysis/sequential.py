"""Tests that stop when the answer is known: evaluation ends as soon as the runs so far decide.

Paired comparison (policy A against B on the same scene keys). Only discordant pairs carry
information on which is better: under H0 (the same success probability, paired) each discordant
pair is "A only" (x = +1) or "B only" (x = -1) with probability 1/2 each, whatever the concordant
pairs do, so given where the discordant pairs fall, the signs are fair coins. The rule is a group
sequential exact sign test (McNemar's exact test, looked at after every round of the run):

    look k (after n_k of the N planned pairs, d_k of them discordant, S_k = A only - B only):
        decide if |S_k| >= c_k, where c_k is the smallest bound whose null probability of a first
        crossing at look k, computed exactly over the signs given d_1..d_k, fits in what the
        spending function allows by then:  alpha (n_k / N)^RHO  minus what earlier looks spent.

The bound at look k uses only the data up to look k, and over all looks the null probability of a
decision is at most alpha (exactly, given the discordant counts; hence unconditionally), however
the run stops. Power equals the fixed-n exact test's within a few points (the spending keeps the
early looks strict), and large effects stop early. A look after at least half the cap also stops
for futility when even the current estimates (with half a pseudo-pair each side) give less than
FUTILITY chance of a decision at the cap: stopping without deciding never adds a false decision.
The design is the cap N: the run's ``--episodes`` per seed times its seeds, recorded beside the
cell's records. A larger cap on the same records is another test, not a continuation; it is
refused (``run.adaptive``).

It replaced a betting e-process (anytime-valid at any cap, by Ville's inequality), which at a
20-point difference, 30 % discordance and a 60-pair cap decided 0.62 of comparisons against the
fixed-n test's 0.80 (``benchmarks/sequential_validity.py`` keeps it as the comparison).

With several comparisons at once (``--until-decided`` over K conditions) each is held to alpha / K
(Bonferroni), so the chance of any false decision stays at alpha.

One policy's rate. The confidence sequence is the set of p not rejected by a Beta(1/2, 1/2)
mixture over the Bernoulli mean: {p : E_n(p) < 1/alpha}, valid uniformly over n; a cell stops when
its half-width is at most the target.
"""
from __future__ import annotations

import itertools
import math
from statistics import NormalDist

import numpy as np
from scipy.special import betaln

PRIOR = (0.5, 0.5)
_NORMAL = NormalDist()
RHO = 2.0
"""Shape of the alpha spending function alpha * t ** RHO (t: the fraction of the planned pairs)."""
FUTILITY = 0.05
"""A look after half the cap stops for futility when the chance of a decision at the cap is below this."""


def spent_by(fraction: float, alpha: float) -> float:
    """Error the looks up to ``fraction`` of the planned pairs may spend between them."""
    return alpha * min(1.0, max(0.0, fraction)) ** RHO


def look_bounds(discordant, fractions, level: float) -> tuple[list[int | None], list[float]]:
    """Each look's bound on |A only - B only| and the null error spent by the looks up to it.

    ``discordant``: the discordant pairs seen by each look (non-decreasing), ``fractions``: each
    look's pairs over the planned pairs. Under H0 the signs are fair coins given these counts, so
    the null mass of the paths still running is exact (a convolution per look); a look's bound is
    the smallest c whose first-crossing mass fits the spending function's allowance by then, None
    when not even |S| = d fits (a look that cannot decide)."""
    mass, d_prev, spent, out, spent_so_far = np.ones(1), 0, 0.0, [], []
    for d, t in zip(discordant, fractions):
        d = int(d)
        if d > d_prev:
            m = d - d_prev
            mass = np.convolve(mass, np.array([math.comb(m, k) for k in range(m + 1)], dtype=float) / 2.0 ** m)
        d_prev = d
        stat = np.abs(2 * np.arange(d + 1) - d)
        tail = np.append(np.cumsum(np.bincount(stat, weights=mass, minlength=d + 1)[::-1])[::-1], 0.0)
        fits = np.flatnonzero(tail[1:d + 1] <= spent_by(t, level) - spent + 1e-12)  # bounds 1..d
        bound = int(fits[0]) + 1 if fits.size else None
        if bound is not None:
            spent += float(tail[bound])
            mass = np.where(stat >= bound, 0.0, mass)
        out.append(bound)
        spent_so_far.append(spent)
    return out, spent_so_far


def sequential_test(outcomes, looks, cap: int, alpha: float = 0.05, comparisons: int = 1,
                    futility: float = FUTILITY) -> dict:
    """The group sequential exact sign test of A against B, replayed over every look so far.

    ``outcomes``: (m,) +1 (A only), -1 (B only), 0 (concordant) in key order; ``looks``: the pair
    counts after which the run looked (increasing, each <= m; the last is the current look);
    ``cap``: the planned pairs N. Held to alpha / ``comparisons``. Returns {"decided": "a" | "b" |
    None, "futile": bool, "look": the pairs at the look that stopped it (or the last), "bound": that
    look's |A only - B only| bound (None when none fits its budget), "spent": null error spent}."""
    x = np.asarray(outcomes, dtype=int)
    level = alpha / max(1, comparisons)
    looks = [int(n) for n in looks]
    discordant = [int(np.count_nonzero(x[:n])) for n in looks]
    bounds, spent = look_bounds(discordant, [n / cap for n in looks], level)
    out = {"decided": None, "futile": False, "look": 0, "bound": None, "spent": 0.0}
    for n, bound, spent_here in zip(looks, bounds, spent):
        s = int(x[:n].sum())
        out.update(look=n, bound=bound, spent=spent_here)
        if bound is not None and abs(s) >= bound:
            return out | {"decided": "a" if s > 0 else "b"}
        if 2 * n >= cap and n < cap and _chance_at_cap(x[:n], cap, level) < futility:
            return out | {"futile": True}
    return out


def _chance_at_cap(seen: np.ndarray, cap: int, level: float) -> float:
    """Normal approximation of the chance that the pairs still to come end in a decision at the cap,
    at the discordance rates seen so far (half a pseudo-pair each side)."""
    n = len(seen)
    p_a = (np.count_nonzero(seen > 0) + 0.5) / (n + 1)
    p_b = (np.count_nonzero(seen < 0) + 0.5) / (n + 1)
    rest = cap - n
    mean = float(seen.sum()) + rest * (p_a - p_b)
    sd = math.sqrt(rest * (p_a + p_b - (p_a - p_b) ** 2))
    bound = _NORMAL.inv_cdf(1 - level / 2) * math.sqrt(max(1.0, np.count_nonzero(seen) + rest * (p_a + p_b)))
    return float(2.0 - _NORMAL.cdf((bound - mean) / sd) - _NORMAL.cdf((bound + mean) / sd))


def enumerated_null_probability(discordant, bounds) -> float:
    """The null probability that a path crosses a look's bound, by enumerating every +-1 sequence of
    ``discordant[-1]`` signs (an independent check of ``look_bounds``'s convolution; small counts only)."""
    signs = np.array(list(itertools.product((1, -1), repeat=int(discordant[-1]))))
    sums = np.cumsum(signs, axis=1)
    crossed = np.zeros(len(signs), bool)
    for d, bound in zip(discordant, bounds):
        if bound is not None and d > 0:
            crossed |= np.abs(sums[:, d - 1]) >= bound
    return float(crossed.mean())


def discordant_outcomes(a, b) -> np.ndarray:
    """+1 where only A succeeded, -1 where only B did, 0 elsewhere (aligned bool arrays)."""
    a, b = np.asarray(a, dtype=bool), np.asarray(b, dtype=bool)
    return (a & ~b).astype(int) - (~a & b).astype(int)


def _log_mixture_ratio(successes: int, n: int, p: np.ndarray, prior=PRIOR) -> np.ndarray:
    a, b = prior
    with np.errstate(divide="ignore", invalid="ignore"):
        log_lik = np.where(successes > 0, successes * np.log(p), 0.0) + \
            np.where(n - successes > 0, (n - successes) * np.log1p(-p), 0.0)
    return betaln(a + successes, b + n - successes) - betaln(a, b) - log_lik


def rate_confidence_sequence(successes: int, n: int, alpha: float = 0.05, grid: int = 4001) -> tuple[float, float]:
    """(lo, hi) of the anytime-valid confidence sequence for a success rate after ``n`` episodes."""
    if n == 0:
        return 0.0, 1.0
    p = np.linspace(0.0, 1.0, grid)
    keep = _log_mixture_ratio(successes, n, p) < math.log(1.0 / alpha)
    if not keep.any():  # cannot happen for a proper mixture; guard anyway
        return successes / n, successes / n
    return float(p[keep].min()), float(p[keep].max())
