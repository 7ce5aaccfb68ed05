"""Has a method learned its task, or was it not trained long enough? Success at level 0 against the
training budget, from stores of one policy trained at several epoch counts (the same demos, the
same scene keys), beside the blind control of the shipped reference.

    python benchmarks/training_budget.py --task push_cube --policy fm_dit \
        --store 10=results/budget/push_cube_fm_dit_e10 --store 20=results/budget/push_cube_fm_dit_e20 \
        --store 30=results/budget/push_cube_fm_dit_e30 [--reference results/reference]

Prints a Markdown table: epochs, success [Wilson 95 %], n, and each budget paired against the
smallest one (discordant pairs, McNemar's exact p) and against the reference's blind control.
"""
from __future__ import annotations

import argparse

from robustbench_sf.analysis.paired import join_pairs, outcomes, pair_counts
from robustbench_sf.analysis.stats import mcnemar_exact, wilson
from robustbench_sf.protocol.conditions import read_current


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="push_cube")
    ap.add_argument("--policy", default="fm_dit")
    ap.add_argument("--condition", default="level0")
    ap.add_argument("--store", action="append", required=True, help="EPOCHS=STORE (repeatable)")
    ap.add_argument("--reference", default="results/reference")
    ap.add_argument("--control", default="a2a_blind")
    args = ap.parse_args()
    ref, _ = read_current(args.reference, task=args.task, condition=args.condition)
    blind = outcomes(ref, args.control)
    runs = []
    for item in args.store:
        epochs, _, path = item.partition("=")
        frame, _ = read_current(path, task=args.task, condition=args.condition)
        runs.append((int(epochs), outcomes(frame, args.policy)))
    runs.sort()
    base_epochs, base = runs[0]
    lo_b, hi_b = wilson(int(blind.sum()), len(blind))
    print(f"{args.policy} on {args.task} ({args.condition}); blind control `{args.control}` of the reference: "
          f"{100 * blind.mean():.0f} [{100 * lo_b:.0f}-{100 * hi_b:.0f}] n={len(blind)}\n")
    print(f"| epochs | success [95 %] | vs {base_epochs} epochs (discordant, p) | vs the blind control "
          "(discordant, p) |\n|---|---|---|---|")
    for epochs, s in runs:
        lo, hi = wilson(int(s.sum()), len(s))
        vs_base = pair_counts(join_pairs(s, base))
        vs_blind = pair_counts(join_pairs(s, blind))
        first = "-" if epochs == base_epochs else (f"{vs_base['only_a']}/{vs_base['only_b']}, "
                                                   f"p = {mcnemar_exact(vs_base['only_a'], vs_base['only_b']):.2g}")
        print(f"| {epochs} | {100 * s.mean():.0f} [{100 * lo:.0f}-{100 * hi:.0f}] n={len(s)} | {first} | "
              f"{vs_blind['only_a']}/{vs_blind['only_b']}, p = "
              f"{mcnemar_exact(vs_blind['only_a'], vs_blind['only_b']):.2g} |")


if __name__ == "__main__":
    main()
