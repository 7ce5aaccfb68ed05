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
from scipy.special import betaln

from robustbench_sf.sequential import simulate_null
from robustbench_sf.stats import mcnemar_exact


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
    only_a, only_b = np.cumsum(a & ~b, axis=1), np.cumsum(~a & b, axis=1)
    decided_at = np.full(n_seq, cap)
    decided = np.zeros(n_seq, dtype=bool)
    right = np.zeros(n_seq, dtype=bool)
    for t in range(look - 1, cap, look):
        k, m = only_a[:, t], only_a[:, t] + only_b[:, t]
        log_e = betaln(0.5 + k, 0.5 + m - k) - betaln(0.5, 0.5) + m * math.log(2.0)
        new = ~decided & (log_e >= math.log(1 / alpha)) & (2 * k != m)
        decided_at[new] = t + 1
        right[new] = (k[new] > m[new] - k[new]) == (p_a > p_b)
        decided |= new
    fixed = np.array([mcnemar_exact(int(x), int(y)) <= alpha for x, y in zip(only_a[:, -1], only_b[:, -1])])
    return {"p_a": p_a, "p_b": p_b, "e_power": float((decided & right).mean()),
            "e_mean_pairs": float(decided_at.mean()), "fixed_power": float(fixed.mean())}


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


if __name__ == "__main__":
    main()
