"""Has a method learned its task, or was it not trained long enough? Success at level 0 against the
training budget, from stores of one policy trained at several epoch counts (the same demos, the
same scene keys), beside the blind control of the shipped reference.

    python benchmarks/training_budget.py --task push_cube --policy fm_dit \
        --store 10=results/budget/push_cube_fm_dit_e10 --store 20=results/budget/push_cube_fm_dit_e20 \
        --store 30=results/budget/push_cube_fm_dit_e30 [--reference results/reference]

Prints a Markdown table: epochs, success [Wilson 95 %], n, and each budget paired against the
smallest one, against the budget before it (where a plateau shows: the step that no longer moves
success) and against the reference's blind control (discordant pairs, McNemar's exact p; against the
control also the paired difference in points with Tango's 95 % interval), and the training wall
time and checkpoint hash each store's manifest records.
"""
from __future__ import annotations

import argparse

from robustbench_sf.analysis.paired import join_pairs, outcomes, pair_counts
from robustbench_sf.analysis.render import points_interval
from robustbench_sf.analysis.stats import mcnemar_exact, paired_difference, wilson
from robustbench_sf.protocol.conditions import read_current
from robustbench_sf.store.manifest import read_manifest


def discordant(a, b, points: bool = False) -> str:
    """``a`` against ``b`` on the scene keys both ran: 'only a / only b, p = McNemar exact', after
    the paired difference in points with Tango's 95 % interval when ``points``."""
    counts = pair_counts(join_pairs(a, b))
    text = f"{counts['only_a']}/{counts['only_b']}, p = {mcnemar_exact(counts['only_a'], counts['only_b']):.2g}"
    return f"{points_interval(paired_difference(**counts))}, {text}" if points else text


def trained(store: str, task: str, policy: str) -> tuple[str, str]:
    """The checkpoint hash and training wall time (minutes, one decimal) that ``store``'s manifest
    records for ``policy``, each '?' where the manifest does not say."""
    info = (((read_manifest(store) or {}).get("tasks") or {}).get(task, {}).get("policies") or {}).get(policy, {})
    wall = info.get("training_wall_s")
    return str(info.get("checkpoint") or "?"), "?" if wall is None else f"{wall / 60:.1f}"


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
        runs.append((int(epochs), outcomes(frame, args.policy), trained(path, args.task, args.policy)))
    runs.sort()
    base_epochs, base, _ = runs[0]
    lo_b, hi_b = wilson(int(blind.sum()), len(blind))
    print(f"{args.policy} on {args.task} ({args.condition}); blind control `{args.control}` of the reference: "
          f"{100 * blind.mean():.0f} [{100 * lo_b:.0f}-{100 * hi_b:.0f}] n={len(blind)}\n")
    print(f"| epochs | success [95 %] | vs {base_epochs} epochs (discordant, p) | vs the budget before "
          "(discordant, p) | minus the blind control [95 %] (discordant, p) | training wall (min) | checkpoint |\n"
          "|---|---|---|---|---|---|---|")
    for i, (epochs, s, (checkpoint, wall)) in enumerate(runs):
        lo, hi = wilson(int(s.sum()), len(s))
        first = "-" if i == 0 else discordant(s, base)
        before = "-" if i == 0 else f"{discordant(s, runs[i - 1][1])} (vs {runs[i - 1][0]})"
        print(f"| {epochs} | {100 * s.mean():.0f} [{100 * lo:.0f}-{100 * hi:.0f}] n={len(s)} | {first} | {before} | "
              f"{discordant(s, blind, points=True)} | {wall} | {checkpoint} |")


if __name__ == "__main__":
    main()
