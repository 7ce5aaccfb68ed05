"""How many paired episodes a comparison needs (``sfbench plan``).

Exact power of McNemar's exact two-sided test at level alpha for n paired episodes when A alone
succeeds with probability ``p10`` and B alone with ``p01`` (effect = p10 - p01, the difference of
the two success rates; discordance = p10 + p01): the number of discordant pairs m is Binomial(n,
p10 + p01), the A-only count given m is Binomial(m, p10 / (p10 + p01)), and the test rejects where
its exact p <= alpha. The smallest n whose power reaches the target is the plan. A pilot run's
records give p10 and p01 directly.
"""
from __future__ import annotations

import numpy as np
from scipy.stats import binom

from robustbench_sf.errors import SfbenchError


def _reject_masks(n_max: int, alpha: float) -> list[np.ndarray]:
    """masks[m][k]: McNemar's exact test rejects with k A-only pairs of m discordant ones."""
    out = []
    for m in range(n_max + 1):
        k = np.arange(m + 1)
        out.append(np.minimum(1.0, 2 * binom.cdf(np.minimum(k, m - k), m, 0.5)) <= alpha if m else k < 0)
    return out


def mcnemar_power(n: int, p10: float, p01: float, alpha: float = 0.05, masks=None) -> float:
    psi = p10 + p01
    if psi <= 0:
        return 0.0
    masks = masks or _reject_masks(n, alpha)
    pm = binom.pmf(np.arange(n + 1), n, psi)
    q = p10 / psi
    return float(sum(pm[m] * binom.pmf(np.arange(m + 1), m, q)[masks[m]].sum() for m in range(n + 1)
                     if pm[m] > 1e-12))


def plan(effect: float, discordance: float, power: float = 0.8, alpha: float = 0.05, n_max: int = 2000) -> dict:
    """{"n", "power", "p10", "p01"}: the smallest number of paired episodes from which on the power
    stays at or above ``power`` (an exact test's power is not monotone in n: the next 10 are checked)."""
    if not 0 < discordance <= 1:
        raise SfbenchError(f"--discordance must be in (0, 1], got {discordance}")
    if not 0 < abs(effect) <= discordance:
        raise SfbenchError(f"--effect must be non-zero and at most the discordance ({discordance}), got {effect}")
    if not 0 < power < 1 or not 0 < alpha < 1:
        raise SfbenchError("--power and --alpha must be in (0, 1)")
    p10, p01 = (discordance + effect) / 2, (discordance - effect) / 2
    from scipy.stats import norm

    za, zb = norm.ppf(1 - alpha / 2), norm.ppf(power)  # Connor's approximation, before any exact work
    approx = (za * discordance ** 0.5 + zb * max(discordance - effect ** 2, 0.0) ** 0.5) ** 2 / effect ** 2
    if approx > 2 * n_max:
        raise SfbenchError(f"about {approx:,.0f} paired episodes would be needed (more than {n_max}); a larger "
                           "effect or discordance?")
    masks = _reject_masks(n_max, alpha)
    powers: dict[int, float] = {}

    def pw(n: int) -> float:
        if n not in powers:
            powers[n] = mcnemar_power(n, p10, p01, alpha, masks)
        return powers[n]

    n = 1
    while n <= n_max and pw(n) < power:  # coarse: double, then walk back
        n *= 2
    n = min(n, n_max)
    start = max(1, n // 2)
    for n in range(start, n_max + 1):
        if pw(n) >= power and all(pw(k) >= power for k in range(n + 1, min(n + 10, n_max) + 1)):
            return {"n": n, "power": pw(n), "p10": p10, "p01": p01}
    raise SfbenchError(f"more than {n_max} paired episodes would be needed; a larger effect or discordance?")


def pilot_rates(frame, a: str, b: str, condition: str | None = None) -> dict:
    """p10, p01 and the pair count estimated from stored paired episodes of A and B."""
    rows = frame if condition is None else frame[frame["condition"] == condition]
    from robustbench_sf.analysis.paired import join_pairs, outcomes

    key = ("condition", "seed", "episode")
    both = join_pairs(outcomes(rows, a, key), outcomes(rows, b, key))
    if both.empty:
        raise SfbenchError(f"no paired episodes of {a} and {b} in the pilot records")
    return {"pairs": len(both), "p10": float((both["a"] & ~both["b"]).mean()),
            "p01": float((~both["a"] & both["b"]).mean())}
