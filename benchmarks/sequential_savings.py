"""What would --until-decided have saved on the stored records? Replays them in key order.

For every task, comparison (A:B) and condition of a results store, the paired episodes are taken
in the order `sfbench run --until-decided` runs them (block b of every seed, then block b + 1;
``--round`` episode indices per seed per block), the group sequential test looks after each round
with the stored pairs as its cap, and the cell stops at the first decision, at a futility stop or
at the cap. Printed: the pairs used against the fixed n, and whether the decision differs from the
fixed-n McNemar exact test at the same alpha.

    python benchmarks/sequential_savings.py --results results/reference --round 5
"""
from __future__ import annotations

import argparse

from robustbench_sf.analysis.sequential import discordant_outcomes, sequential_test
from robustbench_sf.analysis.stats import mcnemar_exact
from robustbench_sf.protocol.conditions import read_current


def replay(frame, a: str, b: str, rnd: int, alpha: float) -> list[dict]:
    rows = []
    for cond, g in frame.groupby("condition"):
        ka = g[g["policy"] == a].set_index(["seed", "episode"])["success"].astype(bool)
        kb = g[g["policy"] == b].set_index(["seed", "episode"])["success"].astype(bool)
        both = ka.to_frame("a").join(kb.rename("b"), how="inner").reset_index()
        if both.empty:
            continue
        both["round"] = both["episode"] // rnd
        both = both.sort_values(["episode", "seed"])  # the test's key order; each round is a prefix
        rounds = both["round"].to_numpy()
        looks = [int((rounds <= r).sum()) for r in sorted(set(rounds.tolist()))]
        test = sequential_test(discordant_outcomes(both["a"], both["b"]), looks, len(both), alpha)
        used, decision = test["look"], test["decided"]
        only_a, only_b = int((both["a"] & ~both["b"]).sum()), int((~both["a"] & both["b"]).sum())
        p = mcnemar_exact(only_a, only_b)
        fixed = ("a" if only_a > only_b else "b") if p <= alpha else None
        rows.append({"condition": cond, "pairs": len(both), "used": used, "sequential": decision, "fixed": fixed,
                     "p": p, "futile": test["futile"]})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", default="results/reference")
    ap.add_argument("--round", type=int, default=5, help="episode indices per seed per look (the run's --batch)")
    ap.add_argument("--alpha", type=float, default=0.05)
    ap.add_argument("--compare", action="append", default=[],
                    help="A:B (repeatable) [default: slotflow:a2a, a2a:a2a_blind and every sighted policy "
                         "against a2a_blind]")
    args = ap.parse_args()
    frame, _ = read_current(args.results)
    print("| task | A:B | condition | pairs | used | saved | sequential | fixed-n McNemar (p) | agreement |")
    print("|---|---|---|---|---|---|---|---|---|")
    total = used = differ = 0
    for task, g in frame.groupby("task"):
        policies = set(g["policy"])
        pairs = [tuple(c.split(":")) for c in args.compare] or sorted(
            {("slotflow", "a2a"), ("a2a", "a2a_blind")} | {(p, "a2a_blind") for p in policies
                                                           if p not in ("a2a_blind", "expert", "random")})
        for a, b in pairs:
            if not {a, b} <= policies:
                continue
            for r in replay(g, a, b, args.round, args.alpha):
                name = {"a": a, "b": b, None: "futile" if r["futile"] else "undecided"}
                seq, fix = r["sequential"], r["fixed"]
                agree = ("same" if seq == fix else "sequential undecided" if seq is None else
                         "only the sequential test decided" if fix is None else "OPPOSITE")
                total, used, differ = total + r["pairs"], used + r["used"], differ + (seq != fix)
                print(f"| {task} | {a}:{b} | {r['condition']} | {r['pairs']} | {r['used']} | "
                      f"{100 * (1 - r['used'] / r['pairs']):.0f} % | {name[r['sequential']]} | "
                      f"{name[r['fixed']]} ({r['p']:.2g}) | {agree} |")
    if total:
        print(f"\nall cells: {used} of {total} paired episodes used ({100 * (1 - used / total):.0f} % saved); "
              f"{differ} cells where the sequential test decided otherwise than the fixed-n test")


if __name__ == "__main__":
    main()
