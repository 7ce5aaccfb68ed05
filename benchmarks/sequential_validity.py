"""Is the --until-decided rule valid, and what does it cost in power? Simulated, no simulator.

Null: two copies of one policy (success rate p each, the two outcomes of a pair correlated by r),
10,000 sequences, looked at after every block of 10 pairs (what `sfbench run --until-decided`
does with --batch 10) up to a cap; the false decision rate must stay <= alpha.
Power: policy A at p_a against B at p_b on paired episodes, cap 60 pairs (the reference's 3 x 20),
against the fixed-n McNemar exact test at n = 60, with the e-process's mean pairs used.

    python benchmarks/sequential_validity.py            # prints both tables (Markdown)
"""
from __future__ import annotations

import argparse
import math

import numpy as np

from robustbench_sf.analysis.sequential import discordant_outcomes, log_e_path, simulate_null
from robustbench_sf.analysis.stats import mcnemar_exact


def paired_outcomes(rng, n_seq: int, pairs: int, p_a: float, p_b: float, r: float):
    """(n_seq, pairs) bool arrays of A's and B's successes with correlation ~r (a shared uniform
    with probability r, the scene-level common random number)."""
    shared = rng.random((n_seq, pairs))
    own_a, own_b = rng.random((n_seq, pairs)), rng.random((n_seq, pairs))
    use_shared = rng.random((n_seq, pairs)) < r
    ua, ub = np.where(use_shared, shared, own_a), np.where(use_shared, shared, own_b)
    return ua < p_a, ub < p_b


def power(p_a: float, p_b: float, r: float = 0.5, n_seq: int = 4000, cap: int = 60, look: int = 10,
          alpha: float = 0.05, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    a, b = paired_outcomes(rng, n_seq, cap, p_a, p_b, r)
    return decide(discordant_outcomes(a, b), cap, look, alpha, p_a > p_b) | {"p_a": p_a, "p_b": p_b}


def decide(outcomes: np.ndarray, cap: int, look: int, alpha: float, a_better: bool) -> dict:
    """The e-process (looks every ``look`` pairs) and fixed-n McNemar on (sequences, cap) outcomes."""
    path = np.maximum.accumulate(log_e_path(outcomes), axis=1)
    lead = np.cumsum(outcomes, axis=1)
    n = len(outcomes)
    decided_at, decided, right = np.full(n, cap), np.zeros(n, bool), np.zeros(n, bool)
    for t in range(look - 1, cap, look):
        new = ~decided & (path[:, t] >= math.log(1 / alpha))
        first = np.argmax(path >= math.log(1 / alpha), axis=1)  # where the path crossed: its side
        decided_at[new] = t + 1
        right[new] = (lead[new, first[new]] > 0) == a_better
        decided |= new
    only_a, only_b = (outcomes > 0).sum(1), (outcomes < 0).sum(1)
    fixed = np.array([mcnemar_exact(int(x), int(y)) <= alpha for x, y in zip(only_a, only_b)])
    return {"e_power": float((decided & right).mean()), "e_mean_pairs": float(decided_at.mean()),
            "fixed_power": float(fixed.mean())}


def discordance_power(p_a_only: float, p_b_only: float, n_seq: int = 20_000, cap: int = 60, look: int = 10,
                      alpha: float = 0.05, seed: int = 0) -> dict:
    """Power when a pair is "A only" with probability ``p_a_only`` and "B only" with ``p_b_only``."""
    u = np.random.default_rng(seed).random((n_seq, cap))
    outcomes = np.where(u < p_a_only, 1, np.where(u < p_a_only + p_b_only, -1, 0))
    return decide(outcomes, cap, look, alpha, p_a_only > p_b_only)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sequences", type=int, default=10_000)
    ap.add_argument("--alpha", type=float, default=0.05)
    args = ap.parse_args()
    print(f"### Null: two copies of one policy, {args.sequences} sequences, alpha {args.alpha}\n")
    print("| success rate | pair correlation | look every | cap (pairs) | false decisions | rate |")
    print("|---|---|---|---|---|---|")
    for rate, corr, look, cap in ((0.5, 0.0, 1, 60), (0.5, 0.3, 10, 60), (0.5, 0.3, 10, 300), (0.2, 0.5, 10, 300),
                                  (0.8, 0.0, 1, 300)):
        out = simulate_null(args.sequences, cap, look, rate, corr, args.alpha, seed=7)
        print(f"| {rate} | {corr} | {look} | {cap} | {out['false_decisions']} | {out['rate']:.4f} |")
    print("\n### Power against fixed-n McNemar (n = 60 pairs), looks every 10 pairs, cap 60, pair correlation 0.5\n")
    print("| A | B | e-process power | mean pairs used | fixed-n McNemar power (60 pairs) |")
    print("|---|---|---|---|---|")
    for p_a, p_b in ((0.5, 0.5), (0.6, 0.5), (0.7, 0.5), (0.8, 0.5), (0.9, 0.5), (0.65, 0.1), (1.0, 0.6)):
        r = power(p_a, p_b, alpha=args.alpha)
        print(f"| {p_a:.2f} | {p_b:.2f} | {r['e_power']:.2f} | {r['e_mean_pairs']:.1f} | {r['fixed_power']:.2f} |")
    print("\n### Power by discordance (a pair is A-only / B-only with these probabilities), cap 60, looks every 10\n")
    print("| A only | B only | difference (points) | e-process power | mean pairs used | fixed-n McNemar power |")
    print("|---|---|---|---|---|---|")
    for pa, pb in ((0.25, 0.05), (0.2, 0.0), (0.3, 0.1), (0.4, 0.2), (0.15, 0.05), (0.1, 0.0), (0.05, 0.0)):
        r = discordance_power(pa, pb, alpha=args.alpha)
        print(f"| {pa} | {pb} | {100 * (pa - pb):.0f} | {r['e_power']:.2f} | {r['e_mean_pairs']:.1f} | "
              f"{r['fixed_power']:.2f} |")


if __name__ == "__main__":
    main()
