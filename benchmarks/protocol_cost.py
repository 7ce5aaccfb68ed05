"""What the evaluation of a results store cost, from its records: core-minutes per task and policy.

    python benchmarks/protocol_cost.py [--results results/runs]

A block of episodes (``batch`` of them in lockstep, one worker) takes as long as its slowest
episode, and every record carries its ``wall_s`` and ``batch``; summing each block's longest wall
gives the core time the evaluation really took, whatever the worker count or how many runs wrote
the store. Prints core-minutes and episode counts per (task, policy) and per task.
"""
from __future__ import annotations

import argparse

import pandas as pd

from robustbench_sf.store.results import ResultsStore


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--results", default="results/runs")
    args = ap.parse_args()
    df = ResultsStore(args.results).read()
    df["block"] = df["episode"] // df["batch"].fillna(1).astype(int)
    blocks = df.groupby(["task", "policy", "condition", "seed", "block", "checkpoint"])["wall_s"].max()
    minutes = blocks.groupby(level=["task", "policy"]).sum() / 60
    out = pd.DataFrame({"core_min": minutes.round(1), "episodes": df.groupby(["task", "policy"]).size()})
    print(out.to_string())
    print("\nper task (core-minutes):")
    print(out.groupby(level="task")["core_min"].sum().round(1).to_string())


if __name__ == "__main__":
    main()
