"""A robustness profile: success against dose, one panel per axis, every policy on the same axes,
and one line per policy and axis saying where success halves.

    python benchmarks/robustness_profile.py --results STORE --task push_cube \
        --axis "inference delay (control steps)=level0:0,delay_1:1,delay_2:2,delay_3:3,delay_4:4" \
        [--axis "NAME=COND:DOSE,..."] [--conditions-file FILE] --out docs/results/NAME.png

Each ``--axis`` names the conditions that form its dose ladder (the dose-0 condition first, e.g.
level0). Success rates come from the store's current records (``read_current``), with Wilson 95 %
intervals; a policy missing a dose is drawn without it. The summary line per policy and axis is
the dose at which success halves, with its interval (``robustbench_sf.analysis.half_dose``: linear
between measured doses, from where the Wilson bounds fall to half the dose-0 rate), or "not
halved within" the largest dose measured, with the lowest rate seen.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import robustbench_sf  # noqa: F401
from robustbench_sf.analysis.half_dose import describe, half_dose
from robustbench_sf.analysis.stats import wilson
from robustbench_sf.protocol.conditions import read_current

PANELS_PER_ROW = 3


def parse_axis(text: str) -> tuple[str, list[tuple[str, float]]]:
    name, _, ladder = text.partition("=")
    steps = [(c, float(d)) for c, d in (item.rsplit(":", 1) for item in ladder.split(","))]
    return name.strip(), steps


def rates(frame, task: str, steps) -> dict[str, list[tuple[float, int, int]]]:
    """policy -> [(dose, successes, n)] in dose order."""
    out: dict[str, list] = {}
    rows = frame[frame["task"] == task]
    for cond, dose in steps:
        for pol, g in rows[rows["condition"] == cond].groupby("policy", sort=True):
            out.setdefault(pol, []).append((dose, int(g["success"].sum()), int(len(g))))
    return out


def _pct(k: int, n: int) -> str:
    lo, hi = wilson(k, n)
    return f"{100 * k / n:.0f} % [{100 * lo:.0f}-{100 * hi:.0f}]"


def summary(pol: str, axis: str, points) -> str:
    dose0 = [p for p in points if p[0] == 0.0]
    if not dose0:
        return f"{pol} / {axis}: no dose-0 episodes"
    _, k0, n0 = dose0[0]
    dose, k, n = min((p for p in points if p[0] > 0), key=lambda p: p[1] / p[2], default=(0.0, k0, n0))
    return (f"{pol} / {axis}: {describe(half_dose(points))} (lowest {_pct(k, n)} at {dose:g}, against "
            f"{_pct(k0, n0)} at 0, n={min(p[2] for p in points)} per dose)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--results", required=True)
    ap.add_argument("--task", default="push_cube")
    ap.add_argument("--axis", action="append", required=True)
    ap.add_argument("--conditions-file")
    ap.add_argument("--out", required=True, help="the figure (.png)")
    args = ap.parse_args()
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frame, _ = read_current(args.results, args.conditions_file)
    axes = [parse_axis(a) for a in args.axis]
    cols = min(len(axes), PANELS_PER_ROW)
    rows = -(-len(axes) // cols)
    fig, panels = plt.subplots(rows, cols, figsize=(5.0 * cols, 3.8 * rows), squeeze=False)
    colour = {pol: f"C{i}" for i, pol in enumerate(sorted(frame["policy"].unique()))}  # one per policy, every panel
    lines = []
    for ax in panels.flat[len(axes):]:
        ax.set_visible(False)
    for (name, steps), ax in zip(axes, panels.flat):
        for pol, points in rates(frame, args.task, steps).items():
            doses = [d for d, _, _ in points]
            bounds = [wilson(k, n) for _, k, n in points]
            ax.plot(doses, [100 * k / n for _, k, n in points], marker="o", color=colour[pol],
                    label=f"{pol} (n={min(n for _, _, n in points)})")
            ax.fill_between(doses, [100 * lo for lo, _ in bounds], [100 * hi for _, hi in bounds], alpha=0.15,
                            color=colour[pol])
            lines.append(summary(pol, name, points))
        ax.set_xlabel(name)
        ax.set_ylabel("success % (Wilson 95 %)")
        ax.set_ylim(-3, 103)
        ax.set_title(args.task)
        ax.legend(loc="lower left", frameon=False)
    fig.tight_layout()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight", metadata={"Software": None})
    plt.close(fig)
    print("\n".join(lines))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
