"""Anytime-valid tests: evaluation that stops as soon as the answer is known.

Paired comparison (policy A against B on the same scene keys). Only discordant pairs carry
information on which is better: under H0 (the same success probability, paired) each discordant
pair is "A only" (x = +1) or "B only" (x = -1) with probability 1/2 each, whatever the concordant
pairs do. The e-process is a betting martingale

    E_m = prod_{i <= m} (1 + lambda_i x_i),   lambda_i = clip(S_{i-1} / (m_{i-1} + 1), -0.7, 0.7)

over the discordant pairs taken in a fixed key order (episode index, then seed: the order in which
``sfbench run --until-decided`` adds them, so every look sees a prefix of it). The bet lambda_i is
predictable (it uses only earlier pairs: S is their sum, m their count; the plug-in Kelly bet,
shrunk towards 0 and capped), so under H0 E is a nonnegative martingale with E_0 = 1 and by Ville's
inequality P(E_m >= 1/alpha for any m) <= alpha. A comparison is decided once the path has crossed
1/alpha at any pair so far, and stopping then, or at any other data-dependent time, keeps the false
decision rate at alpha. Betting on either sign makes it two-sided. It replaced a Beta(1/2, 1/2)
mixture, which is valid but bets on every effect size at once: at a 20-point difference, 30 %
discordance and a 60-pair cap the bet decides 0.62 of comparisons against the mixture's 0.54
(fixed-n McNemar: 0.80; ``benchmarks/sequential_validity.py``).

With several comparisons at once (``--until-decided`` over K conditions) each is held to K/alpha
(Bonferroni on e-values), so the chance of any false decision stays at alpha.

One policy's rate. The confidence sequence is the set of p not rejected by a Beta(1/2, 1/2)
mixture over the Bernoulli mean: {p : E_n(p) < 1/alpha}, valid uniformly over n; a cell stops when
its half-width is at most the target.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.special import betaln

PRIOR = (0.5, 0.5)
MAX_BET = 0.7
"""The largest fraction of its wealth the paired e-process stakes on one discordant pair."""
SHRINK = 1.0
"""Pseudo-count that shrinks the plug-in bet towards 0 while few discordant pairs are seen."""


def log_e_path(outcomes) -> np.ndarray:
    """Log e-value of the paired betting e-process after each discordant pair; ``outcomes``: (..., m)
    array of +1 (A only) and -1 (B only), 0 for a concordant pair (no bet, no change), in key order."""
    x = np.asarray(outcomes, dtype=float)
    log_e = np.zeros(x.shape)
    total, count, current = np.zeros(x.shape[:-1]), np.zeros(x.shape[:-1]), np.zeros(x.shape[:-1])
    for i in range(x.shape[-1]):
        xi = x[..., i]
        bet = np.clip(total / (count + SHRINK), -MAX_BET, MAX_BET)
        current = current + np.log1p(bet * xi)
        total, count = total + xi, count + (xi != 0)
        log_e[..., i] = current
    return log_e


def paired_e_value(outcomes) -> float:
    """The e-process after the discordant ``outcomes`` (+1 A only, -1 B only, key order)."""
    path = log_e_path(outcomes)
    return float(math.exp(min(path[-1], 700.0))) if path.size else 1.0


def paired_decision(outcomes, alpha: float = 0.05, comparisons: int = 1) -> str | None:
    """'a' or 'b' (which is better) once the e-process has reached ``comparisons``/alpha at any pair so
    far, else None (undecided). The side is the sign of the discordant sum where it first crossed."""
    path = log_e_path(outcomes)
    crossed = np.flatnonzero(path >= math.log(comparisons / alpha))
    if not crossed.size:
        return None
    lead = float(np.sum(np.asarray(outcomes, dtype=float)[: crossed[0] + 1]))
    return "a" if lead > 0 else "b"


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


def simulate_null(sequences: int = 10_000, max_pairs: int = 300, look_every: int = 10, rate: float = 0.5,
                  correlation: float = 0.3, alpha: float = 0.05, seed: int = 0) -> dict:
    """False decision rate of the paired e-process on ``sequences`` null sequences: two copies of
    one policy (success ``rate`` each, outcomes of a pair correlated by ``correlation``), looked at
    after every ``look_every`` pairs up to ``max_pairs`` (a look decides if the path crossed at any
    pair before it). Returns {"false_decisions", "rate", ...}."""
    rng = np.random.default_rng(seed)
    p_disc = 2 * rate * (1 - rate) * (1 - correlation)  # P(exactly one of the two succeeds)
    disc = rng.random((sequences, max_pairs)) < p_disc
    sign = np.where(rng.random((sequences, max_pairs)) < 0.5, 1, -1)
    path = log_e_path(np.where(disc, sign, 0))
    looks = np.arange(look_every - 1, max_pairs, look_every)
    crossed = np.maximum.accumulate(path, axis=1)[:, looks] >= math.log(1.0 / alpha)
    decided = crossed.any(axis=1)
    return {"false_decisions": int(decided.sum()), "rate": float(decided.mean()), "sequences": sequences,
            "max_pairs": max_pairs, "look_every": look_every}
