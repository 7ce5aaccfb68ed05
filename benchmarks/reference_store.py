"""The shipped reference store as a product: its size on disk and in git (every version), and how
long `sfbench table` (per task) and `sfbench report` (every page) take on it, each a fresh process
as a user runs it, median of ``--repeats``, against the 10 s target for the report.

    python benchmarks/reference_store.py [--results results/reference] [--repeats 3]

Run it on an idle machine: a training job beside it doubles the times.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPORT_TARGET_S = 10.0


def timed(cmd: list[str], repeats: int) -> float:
    """Median wall seconds of ``cmd`` (a fresh process each time; its output discarded)."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def git_bytes(path: Path) -> int | None:
    """Bytes of every blob that ever lay under ``path`` in this repository's history (None outside git)."""
    try:
        objects = subprocess.run(["git", "rev-list", "--objects", "--all", "--", str(path)], check=True,
                                 capture_output=True, text=True).stdout.split("\n")
        ids = "\n".join(line.split()[0] for line in objects if line.strip()) + "\n"
        sizes = subprocess.run(["git", "cat-file", "--batch-check=%(objecttype) %(objectsize)"], input=ids, check=True,
                               capture_output=True, text=True).stdout.split("\n")
    except (OSError, subprocess.CalledProcessError):
        return None
    return sum(int(s.split()[1]) for s in sizes if s.startswith("blob "))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--results", type=Path, default=Path("results/reference"))
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    manifest = json.loads((args.results / "manifest.json").read_text())
    disk = sum(p.stat().st_size for p in args.results.rglob("*") if p.is_file())
    in_git = git_bytes(args.results)
    episodes = sum(t["episodes"] for t in manifest["tasks"].values())
    print(f"store {args.results}: {episodes} episodes, {disk / 1e3:.0f} KB on disk, "
          + (f"{in_git / 1e6:.2f} MB in git (every version)" if in_git is not None else "not in git"))
    sfbench = [sys.executable, "-m", "robustbench_sf"]
    env_threads = os.environ.get("OMP_NUM_THREADS", "(unset)")
    for task in sorted(manifest["tasks"]):
        s = timed([*sfbench, "table", "--task", task, "--results", str(args.results)], args.repeats)
        print(f"sfbench table --task {task}: {s:.1f} s (median of {args.repeats})")
    with tempfile.TemporaryDirectory() as tmp:
        s = timed([*sfbench, "report", "--results", str(args.results), "--out", tmp], args.repeats)
    print(f"sfbench report (every page): {s:.1f} s (median of {args.repeats}); target <= {REPORT_TARGET_S:.0f} s: "
          f"ratio {s / REPORT_TARGET_S:.2f} -> {'met' if s <= REPORT_TARGET_S else 'MISSED'} "
          f"(OMP_NUM_THREADS={env_threads})")


if __name__ == "__main__":
    main()
