"""What an axis costs each policy, paired, and how two policies compare under it: from one store
whose policies ran level 0 and the axis's conditions on the same scene keys.

    python benchmarks/axis_effects.py --results results/axes/push_cube --task push_cube \
        [--compare slotflow,a2a [--compare a2a,a2a_blind]] [-c delay_1 -c delay_2]

Prints Markdown: success [Wilson 95 %] per policy and condition; each condition's paired change
from level 0 per policy (Tango's 95 % interval, discordant pairs, McNemar's exact p); each compared
pair of policies (``--compare``, repeatable) paired under each condition; and each policy's
measured act() time (ms) with the control steps it spans at the tasks' 20 Hz (50 ms a step).
"""
from __future__ import annotations

import argparse
import math

from robustbench_sf.analysis.paired import join_pairs, outcomes, pair_counts
from robustbench_sf.analysis.render import points_interval
from robustbench_sf.analysis.stats import mcnemar_exact, paired_difference, wilson
from robustbench_sf.protocol.conditions import read_current

STEP_MS = 50.0  # the tasks' control period (20 Hz)


def cell(series) -> str:
    if not len(series):
        return "not run"
    lo, hi = wilson(int(series.sum()), len(series))
    return f"{100 * series.mean():.0f} [{100 * lo:.0f}-{100 * hi:.0f}] n={len(series)}"


def paired(a, b) -> str:
    joined = join_pairs(a, b)
    if not len(joined):
        return "not run | - | - | 0"
    counts = pair_counts(joined)
    p = mcnemar_exact(counts["only_a"], counts["only_b"])
    return (f"{points_interval(paired_difference(**counts))} | {counts['only_a']}/{counts['only_b']} | "
            f"{p:.3g} | {len(joined)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", required=True)
    ap.add_argument("--task", default="push_cube")
    ap.add_argument("--compare", action="append", default=[],
                    help="A,B: two policies of the store, paired per condition (repeat for more pairs)")
    ap.add_argument("--control", default="level0")
    ap.add_argument("-c", "--condition", action="append", default=None)
    ap.add_argument("--conditions-file", default=None, help="TOML file of the store's own conditions")
    args = ap.parse_args()
    frame, _ = read_current(args.results, args.conditions_file, task=args.task)
    conditions = args.condition or sorted(set(frame["condition"]) - {args.control})
    policies = sorted(frame["policy"].unique())
    pairs = [pair.split(",") for pair in args.compare]
    for pair in pairs:
        if len(pair) != 2 or not set(pair) <= set(policies):
            ap.error(f"--compare {','.join(pair)}: name two of the store's policies, A,B ({', '.join(policies)})")
    print(f"## Success on {args.task} (% [Wilson 95 %], paired scene keys)\n")
    print("| policy | " + " | ".join([args.control, *conditions]) + " |")
    print("|---|" + "---|" * (1 + len(conditions)))
    for pol in policies:
        rows = frame[frame["policy"] == pol]
        print(f"| {pol} | " + " | ".join(cell(outcomes(rows[rows["condition"] == c], pol))
                                         for c in [args.control, *conditions]) + " |")
    print(f"\n## What each condition costs, paired against {args.control} (same policy, same scene keys)\n")
    print("| policy | condition | change [95 %] | only condition / only level 0 | McNemar p | pairs |")
    print("|---|---|---|---|---|---|")
    for pol in policies:
        rows = frame[frame["policy"] == pol]
        base = outcomes(rows[rows["condition"] == args.control], pol)
        for c in conditions:
            print(f"| {pol} | {c} | {paired(outcomes(rows[rows['condition'] == c], pol), base)} |")
    for a, b in pairs:
        print(f"\n## {a} against {b}, paired, per condition\n")
        print(f"| condition | {a} - {b} [95 %] | only {a} / only {b} | McNemar p | pairs |")
        print("|---|---|---|---|---|")
        for c in [args.control, *conditions]:
            rows = frame[frame["condition"] == c]
            print(f"| {c} | {paired(outcomes(rows[rows['policy'] == a], a), outcomes(rows[rows['policy'] == b], b))} |")
    print(f"\n## act() time as recorded ({args.control} episodes; one CPU thread per worker; at --batch > 1 one "
          "call serves the block)\n")
    print("| policy | infer_ms_mean, median over episodes | control steps it spans at 20 Hz |")
    print("|---|---|---|")
    for pol in policies:
        ms = frame[(frame["policy"] == pol) & (frame["condition"] == args.control)]["infer_ms_mean"].median()
        print(f"| {pol} | {ms:.1f} | {max(1, math.ceil(ms / STEP_MS))} |")


if __name__ == "__main__":
    main()
