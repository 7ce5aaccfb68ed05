"""Exact coverage of the paired-difference interval at n pairs, against Newcombe's method 10 (the
interval sfbench printed before Tango's): every (A only, B only) count enumerated, weighted by its
multinomial probability. Common random numbers put most comparisons at few discordant pairs, often
all one way, which is where Newcombe's hybrid collapses.

    python benchmarks/paired_interval_coverage.py [--n 60]
"""
from __future__ import annotations

import argparse
import math

import numpy as np
from scipy.stats import multinomial

from robustbench_sf.analysis.stats import exact_coverage, wilson

Z = 1.959964


def newcombe(both: int, only_a: int, only_b: int, neither: int) -> tuple[float, float]:
    """Newcombe (1998) method 10: the two rates' Wilson intervals combined through phi."""
    n = both + only_a + only_b + neither
    p1, p2 = (both + only_a) / n, (both + only_b) / n
    l1, u1 = wilson(both + only_a, n)
    l2, u2 = wilson(both + only_b, n)
    den = (both + only_a) * (only_b + neither) * (both + only_b) * (only_a + neither)
    phi = (both * neither - only_a * only_b) / math.sqrt(den) if den > 0 else 0.0
    d = p1 - p2
    lo = (p1 - l1) ** 2 - 2 * phi * (p1 - l1) * (u2 - p2) + (u2 - p2) ** 2
    hi = (u1 - p1) ** 2 - 2 * phi * (u1 - p1) * (p2 - l2) + (p2 - l2) ** 2
    return d - math.sqrt(max(lo, 0.0)), d + math.sqrt(max(hi, 0.0))


def newcombe_coverage(n: int, pa: float, pb: float, both_rate: float = 0.5) -> float:
    """Newcombe's coverage with the concordant pairs split ``both_rate`` : 1 - ``both_rate``
    (it depends on them, Tango's does not)."""
    total = 0.0
    rest = 1 - pa - pb
    probs = [both_rate * rest, pa, pb, (1 - both_rate) * rest]
    for b in range(n + 1):
        for c in range(n + 1 - b):
            m = n - b - c
            for k in range(m + 1):
                p = multinomial.pmf([k, b, c, m - k], n, probs)
                if p < 1e-12:
                    continue
                lo, hi = newcombe(k, b, c, m - k)
                total += p * (lo - 1e-9 <= pa - pb <= hi + 1e-9)
    return total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=60)
    args = ap.parse_args()
    grid = [(0.0, 0.0), (0.01, 0.0), (0.03, 0.0), (0.05, 0.0), (0.1, 0.0), (0.1, 0.02), (0.2, 0.05), (0.3, 0.0),
            (0.3, 0.1), (0.45, 0.45)]
    print(f"### Exact coverage of the paired-difference 95 % interval, n = {args.n} pairs\n")
    print("| A only | B only | Tango (sfbench) | Newcombe method 10 (before) |\n|---|---|---|---|")
    for pa, pb in grid:
        print(f"| {pa} | {pb} | {exact_coverage(args.n, pa, pb):.3f} | {newcombe_coverage(args.n, pa, pb):.3f} |")
    fine = np.round(np.arange(0, 0.61, 0.02), 2)
    fine = np.unique(np.r_[fine, 0.01, 0.03])
    worst = min((exact_coverage(args.n, a, b), a, b) for a in fine for b in fine if a >= b and a + b <= 0.96)
    print(f"\nTango's lowest coverage over {len(fine)} x {len(fine)} grid points (A only >= B only, symmetric): "
          f"{worst[0]:.3f} at ({worst[1]}, {worst[2]})")


if __name__ == "__main__":
    main()
