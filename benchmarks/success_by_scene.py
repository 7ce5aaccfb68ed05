"""Success split by one drawn scene parameter, per policy, from the episode records.

    python benchmarks/success_by_scene.py --results results/runs --task close_box --condition level0 \
        --param scene.box_yaw --edges -0.8,0.8 [--labels "hinge right,hinge robot side,hinge left"]

``--param`` is a dotted path into a record's ``params`` (what the episode drew; e.g. ``scene.box_yaw``,
radians, ``scene.box_xy.0``, metres, or ``scene.cube_xy.absmax``); ``--edges`` cut its values into
bins. Prints one Markdown table: success % [Wilson 95 %] and n per bin, one row per policy (the
newest checkpoint of each, as in ``sfbench table``). It answers "where does the policy fail?" when
a cell sits below the expert.
"""
from __future__ import annotations

import argparse
import json

import numpy as np

from robustbench_sf.analysis.stats import wilson
from robustbench_sf.store.results import ResultsStore, select_current


def value_at(params: str, path: str) -> float:
    """The value at dotted ``path``; a last part ``absmax`` reduces a vector to its largest
    absolute entry (``scene.cube_xy.absmax``: how far the cube sits from the centre per axis, m)."""
    node = json.loads(params)
    for part in path.split("."):
        if part == "absmax":
            return float(np.max(np.abs(node)))
        node = node[int(part)] if isinstance(node, list) else node[part]
    return float(node)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--results", default="results/runs")
    ap.add_argument("--task", required=True)
    ap.add_argument("--condition", default="level0")
    ap.add_argument("--param", required=True)
    ap.add_argument("--edges", required=True, help="comma-separated bin edges")
    ap.add_argument("--labels", default=None, help="comma-separated bin names (one more than the edges)")
    args = ap.parse_args()
    edges = [float(e) for e in args.edges.split(",")]
    labels = args.labels.split(",") if args.labels else (
        [f"< {edges[0]}"] + [f"{a}-{b}" for a, b in zip(edges, edges[1:])] + [f">= {edges[-1]}"])
    frame, _ = select_current(ResultsStore(args.results).read(task=args.task, condition=args.condition))
    frame = frame.assign(bin=np.digitize([value_at(p, args.param) for p in frame["params"]], edges))
    print(f"{args.task} / {args.condition}: success by {args.param}\n")
    print("| policy | all | " + " | ".join(labels) + " |")
    print("|---" * (len(labels) + 2) + "|")
    for policy, rows in frame.groupby("policy"):
        cells = []
        for part in [rows] + [rows[rows["bin"] == i] for i in range(len(labels))]:
            k, n = int(part["success"].sum()), len(part)
            lo, hi = wilson(k, n) if n else (float("nan"),) * 2
            cells.append(f"{100 * k / n:.0f} [{100 * lo:.0f}-{100 * hi:.0f}] n={n}" if n else "-")
        print(f"| {policy} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
