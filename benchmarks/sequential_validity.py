"""Is the --until-decided rule valid, and what does it cost in power? Simulated, no simulator.

Null: two copies of one policy (success rate p each, the two outcomes of a pair correlated by r),
10,000 sequences, looked at after every block of pairs (what `sfbench run --until-decided` does
with --batch) up to a cap; the false decision rate must stay <= alpha. An exact check beside it:
for one pattern of discordant counts the null decision probability summed over every sign
sequence. Power: policy A against B on paired episodes, cap 60 pairs (the reference's 3 x 20),
against the fixed-n McNemar exact test at n = 60 and the betting e-process sfbench used before
(kept here as the comparison), with each sequential rule's mean pairs used.

    python benchmarks/sequential_validity.py            # prints the tables (Markdown)
"""
from __future__ import annotations

import argparse
import math

import numpy as np

from robustbench_sf.analysis.sequential import (
    discordant_outcomes,
    enumerated_null_probability,
    look_bounds,
    sequential_test,
)
from robustbench_sf.analysis.stats import mcnemar_exact


def e_process_log_path(outcomes: np.ndarray, max_bet: float = 0.7, shrink: float = 1.0) -> np.ndarray:
    """Log wealth of the betting e-process sfbench used before: bet clip(S / (m + 1), +-0.7) on each
    discordant pair ((..., m) outcomes, +1 / -1 / 0); decided once it crosses log(1/alpha)."""
    x = np.asarray(outcomes, dtype=float)
    log_e = np.zeros(x.shape)
    total, count, current = np.zeros(x.shape[:-1]), np.zeros(x.shape[:-1]), np.zeros(x.shape[:-1])
    for i in range(x.shape[-1]):
        bet = np.clip(total / (count + shrink), -max_bet, max_bet)
        current = current + np.log1p(bet * x[..., i])
        total, count = total + x[..., i], count + (x[..., i] != 0)
        log_e[..., i] = current
    return log_e


def paired_outcomes(rng, n_seq: int, pairs: int, p_a: float, p_b: float, r: float):
    """(n_seq, pairs) bool arrays of A's and B's successes with correlation ~r (a shared uniform
    with probability r, the scene-level common random number)."""
    shared = rng.random((n_seq, pairs))
    own_a, own_b = rng.random((n_seq, pairs)), rng.random((n_seq, pairs))
    use_shared = rng.random((n_seq, pairs)) < r
    ua, ub = np.where(use_shared, shared, own_a), np.where(use_shared, shared, own_b)
    return ua < p_a, ub < p_b


def decide(outcomes: np.ndarray, cap: int, look: int, alpha: float, a_better: bool | None) -> dict:
    """The group sequential test, the old e-process (both looking every ``look`` pairs) and fixed-n
    McNemar on (sequences, cap) outcomes. ``a_better`` None: the null (any decision is false)."""
    looks = list(range(look, cap + 1, look))
    if looks[-1] != cap:
        looks.append(cap)
    right = used = 0
    for x in outcomes:
        test = sequential_test(x, looks, cap, alpha)
        used += test["look"]
        right += test["decided"] is not None and (a_better is None or (test["decided"] == "a") == a_better)
    path = np.maximum.accumulate(e_process_log_path(outcomes), axis=1)
    lead = np.cumsum(outcomes, axis=1)
    e_right, e_used, decided = 0, np.full(len(outcomes), cap), np.zeros(len(outcomes), bool)
    first = np.argmax(path >= math.log(1 / alpha), axis=1)
    for t in (n - 1 for n in looks):
        new = ~decided & (path[:, t] >= math.log(1 / alpha))
        e_used[new] = t + 1
        side = lead[new, first[new]] > 0
        e_right += int(new.sum() if a_better is None else (side == a_better).sum())
        decided |= new
    fixed = np.mean([mcnemar_exact(int(a), int(b)) <= alpha
                     for a, b in zip((outcomes > 0).sum(1), (outcomes < 0).sum(1))])
    n = len(outcomes)
    return {"power": right / n, "mean_pairs": used / n, "e_power": e_right / n, "e_mean_pairs": float(e_used.mean()),
            "fixed_power": float(fixed)}


def discordance_outcomes(p_a_only: float, p_b_only: float, n_seq: int, cap: int, seed: int) -> np.ndarray:
    u = np.random.default_rng(seed).random((n_seq, cap))
    return np.where(u < p_a_only, 1, np.where(u < p_a_only + p_b_only, -1, 0))


def exact_null(discordant: list[int], fractions: list[float], alpha: float) -> tuple[float, float]:
    """(null decision probability over every sign sequence, what the test says it spent) for one
    pattern of discordant counts at the looks."""
    bounds, spent = look_bounds(discordant, fractions, alpha)
    return enumerated_null_probability(discordant, bounds), spent[-1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sequences", type=int, default=10_000)
    ap.add_argument("--power-sequences", type=int, default=4000)
    ap.add_argument("--alpha", type=float, default=0.05)
    args = ap.parse_args()
    a = args.alpha
    print(f"### Null: two copies of one policy, {args.sequences} sequences, alpha {a}\n")
    print("| success rate | pair correlation | look every | cap (pairs) | false decisions | rate | "
          "old e-process rate |\n|---|---|---|---|---|---|---|")
    for rate, corr, look, cap in ((0.5, 0.0, 1, 60), (0.5, 0.3, 10, 60), (0.5, 0.3, 15, 60), (0.2, 0.5, 10, 120),
                                  (0.8, 0.0, 5, 60)):
        x, y = paired_outcomes(np.random.default_rng(7), args.sequences, cap, rate, rate, corr)
        r = decide(discordant_outcomes(x, y), cap, look, a, None)
        print(f"| {rate} | {corr} | {look} | {cap} | {round(r['power'] * args.sequences)} | {r['power']:.4f} | "
              f"{r['e_power']:.4f} |", flush=True)
    print(f"\n### Exact null: every sign sequence, one pattern of discordant counts at the looks (alpha {a})\n")
    print("| discordant pairs at the looks | looks at (fraction of the cap) | P(decision) by enumeration | "
          "spent, by the test |\n|---|---|---|---|")
    for disc, frac in (([3, 7, 10, 14, 17, 20], [1 / 6, 2 / 6, 3 / 6, 4 / 6, 5 / 6, 1]),
                       ([8, 16], [0.5, 1.0]), ([2, 5, 9, 12, 18], [0.2, 0.4, 0.6, 0.8, 1.0])):
        p, spent = exact_null(disc, frac, a)
        print(f"| {disc} | {', '.join(f'{f:.2f}' for f in frac)} | {p:.5f} | {spent:.5f} |", flush=True)
    print("\n### Power against fixed-n McNemar (n = 60 pairs), looks every 10 pairs, cap 60, pair correlation 0.5\n")
    print("| A | B | group sequential power | mean pairs used | old e-process power | its mean pairs | "
          "fixed-n McNemar power (60 pairs) |\n|---|---|---|---|---|---|---|")
    for p_a, p_b in ((0.5, 0.5), (0.6, 0.5), (0.7, 0.5), (0.8, 0.5), (0.9, 0.5), (0.65, 0.1), (1.0, 0.6),
                     (0.05, 0.0), (0.0, 0.0)):
        x, y = paired_outcomes(np.random.default_rng(0), args.power_sequences, 60, p_a, p_b, 0.5)
        r = decide(discordant_outcomes(x, y), 60, 10, a, (p_a > p_b) if p_a != p_b else None)
        print(f"| {p_a:.2f} | {p_b:.2f} | {r['power']:.2f} | {r['mean_pairs']:.1f} | {r['e_power']:.2f} | "
              f"{r['e_mean_pairs']:.1f} | {r['fixed_power']:.2f} |", flush=True)
    print("\n### Power by discordance (a pair is A-only / B-only with these probabilities), cap 60, looks every 10\n")
    print("| A only | B only | difference (points) | group sequential power | mean pairs used | old e-process power | "
          "fixed-n McNemar power |\n|---|---|---|---|---|---|---|")
    for pa, pb in ((0.25, 0.05), (0.2, 0.0), (0.3, 0.1), (0.4, 0.2), (0.15, 0.05), (0.1, 0.0), (0.05, 0.0)):
        r = decide(discordance_outcomes(pa, pb, args.power_sequences, 60, 0), 60, 10, a, pa > pb)
        print(f"| {pa} | {pb} | {100 * (pa - pb):.0f} | {r['power']:.2f} | {r['mean_pairs']:.1f} | "
              f"{r['e_power']:.2f} | {r['fixed_power']:.2f} |", flush=True)


if __name__ == "__main__":
    main()
