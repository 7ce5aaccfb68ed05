"""Is a floor column's cause what the demos cover? One policy trained on two demo sets (the standard
one and one recorded under a condition: `sfbench demos --condition`), both evaluated on the same
scene keys, paired per condition. With ``--setting``, the two stores hold one checkpoint under two
evaluation settings instead (e.g. `sfbench run --action-steps`), paired the same way.

    python benchmarks/demo_coverage.py --task push_cube --policy score_unet \
        --store standard=results/demo_coverage/push_cube_score_unet_standard \
        --store joints=results/demo_coverage/push_cube_score_unet_joints \
        --conditions level0,joints

Prints a Markdown table: per condition each demo set's success [Wilson 95 %] and the second paired
against the first (discordant pairs, Tango's interval, McNemar's exact p), and, with ``--control
STORE:POLICY``, that policy's rate where its store has the condition (the blind control).
"""
from __future__ import annotations

import argparse

from robustbench_sf.analysis.paired import join_pairs, outcomes, pair_counts
from robustbench_sf.analysis.render import points_interval
from robustbench_sf.analysis.stats import mcnemar_exact, paired_difference, wilson
from robustbench_sf.protocol.conditions import read_current


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="push_cube")
    ap.add_argument("--policy", default="score_unet")
    ap.add_argument("--store", action="append", required=True, help="LABEL=STORE (two)")
    ap.add_argument("--conditions", default="level0")
    ap.add_argument("--conditions-file", default=None)
    ap.add_argument("--control", default=None, help="STORE:POLICY, e.g. results/reference:a2a_blind")
    ap.add_argument("--setting", default=None, help="what the two stores differ in when it is not the demo set "
                    "(e.g. 'actions per chunk' for two `run --action-steps` stores of one checkpoint)")
    args = ap.parse_args()
    (la, pa), (lb, pb) = [s.split("=", 1) for s in args.store[:2]]
    fa, _ = read_current(pa, args.conditions_file, task=args.task)
    fb, _ = read_current(pb, args.conditions_file, task=args.task)
    if args.setting:
        print(f"{args.policy} on {args.task}, {args.setting} `{la}` and `{lb}`, the same scene keys\n")
    else:
        print(f"{args.policy} on {args.task}, trained on the `{la}` and the `{lb}` demo set, the same scene keys\n")
    col = "" if args.setting else " demos"
    control = None
    if args.control:
        store, _, name = args.control.rpartition(":")
        control = (name, read_current(store, args.conditions_file, task=args.task)[0])
    head = f" {control[0]} (control) |" if control else ""
    print(f"| condition | {la}{col} | {lb}{col} | {lb}-only / {la}-only | {lb} - {la} [95 %] | p |{head}\n"
          f"|---|---|---|---|---|---|{'---|' if control else ''}")
    for cond in args.conditions.split(","):
        a = outcomes(fa[fa["condition"] == cond], args.policy)
        b = outcomes(fb[fb["condition"] == cond], args.policy)
        n = pair_counts(join_pairs(b, a))
        cells = [rate(s) if len(s) else "-" for s in (a, b)]
        paired = sum(n.values()) > 0
        tail = ""
        if control:
            c = outcomes(control[1][control[1]["condition"] == cond], control[0])
            tail = f" {rate(c) if len(c) else '-'} |"
        test = (f"{n['only_a']} / {n['only_b']} | {points_interval(paired_difference(**n))} | "
                f"{mcnemar_exact(n['only_a'], n['only_b']):.2g}") if paired else "- | - | -"
        print(f"| {cond} | {cells[0]} | {cells[1]} | {test} |{tail}")


def rate(s) -> str:
    """Success [Wilson 95 %] n of a bool series, in points."""
    lo, hi = wilson(int(s.sum()), len(s))
    return f"{100 * s.mean():.0f} [{100 * lo:.0f}-{100 * hi:.0f}] n={len(s)}"


if __name__ == "__main__":
    main()
