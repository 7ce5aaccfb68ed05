"""Anytime-valid tests: evaluation that stops as soon as the answer is known.

Paired comparison (policy A against B on the same scene keys). Only discordant pairs carry
information on which is better: under H0 (the same success probability, paired) each discordant
pair is "A only" with probability 1/2, whatever the concordant pairs do. The e-process is the
mixture likelihood ratio

    E_m = integral theta^k (1 - theta)^(m - k) dBeta(theta; 1/2, 1/2) / (1/2)^m

after m discordant pairs of which k are "A only" (Robbins' mixture martingale; a Bayes factor
against theta = 1/2 with Jeffreys' prior). Under H0 it is a nonnegative martingale with E_0 = 1,
so by Ville's inequality P(E_m >= 1/alpha for any m) <= alpha: stopping the first time it crosses
1/alpha, or at any other data-dependent time, keeps the false decision rate at alpha. The mixture
over theta on both sides of 1/2 makes it two-sided. It was chosen over a fixed-n McNemar test
(invalid when peeked at) and over alpha-spending group-sequential designs (which fix the look
schedule in advance) because a user may stop, resume or extend a run at any point.

One policy's rate. The confidence sequence is the set of p not rejected by the same kind of mixture
(Beta(1/2, 1/2) over the Bernoulli mean): {p : E_n(p) < 1/alpha}, valid uniformly over n; a cell
stops when its half-width is at most the target.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.special import betaln

PRIOR = (0.5, 0.5)


def paired_e_value(only_a: int, only_b: int, prior: tuple[float, float] = PRIOR) -> float:
    """The e-process after ``only_a`` + ``only_b`` discordant pairs (see module docstring)."""
    a, b = prior
    m = only_a + only_b
    log_e = betaln(a + only_a, b + only_b) - betaln(a, b) + m * math.log(2.0)
    return float(math.exp(min(log_e, 700.0)))


def paired_decision(only_a: int, only_b: int, alpha: float = 0.05) -> str | None:
    """'a' or 'b' (which is better) once the e-process reaches 1/alpha, else None (undecided)."""
    if paired_e_value(only_a, only_b) >= 1.0 / alpha and only_a != only_b:
        return "a" if only_a > only_b else "b"
    return None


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
    after every ``look_every`` pairs up to ``max_pairs``. Returns {"false_decisions", "rate"}."""
    rng = np.random.default_rng(seed)
    p_disc = 2 * rate * (1 - rate) * (1 - correlation)  # P(exactly one of the two succeeds)
    disc = rng.random((sequences, max_pairs)) < p_disc
    a_only = disc & (rng.random((sequences, max_pairs)) < 0.5)
    k, m = np.cumsum(a_only, axis=1), np.cumsum(disc, axis=1)
    looks = np.arange(look_every - 1, max_pairs, look_every)
    decided = np.zeros(sequences, dtype=bool)
    threshold = math.log(1.0 / alpha)
    for t in looks:
        log_e = betaln(0.5 + k[:, t], 0.5 + m[:, t] - k[:, t]) - betaln(0.5, 0.5) + m[:, t] * math.log(2.0)
        decided |= (log_e >= threshold) & (2 * k[:, t] != m[:, t])
    return {"false_decisions": int(decided.sum()), "rate": float(decided.mean()), "sequences": sequences,
            "max_pairs": max_pairs, "look_every": look_every}
