"""Time the README's "put your policy beside the reference" walkthrough, as a new user runs it.

Trains one policy that is not a push_cube reference row (VITA by default) at the test profile,
runs it on push_cube at level0 and level2, 3 seeds x 20 episodes, and asks for the reference table
from the shipped store (``results/reference``): no reference policy is trained or run. Prints each
step's wall time and the table's pairing lines.

    python benchmarks/new_policy_walkthrough.py [--policy vita] [--workers 1] [--keep DIR]
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SFBENCH = [str(Path(sys.executable).parent / "sfbench")]  # the console script beside this Python


def step(name: str, args: list[str], cwd: Path) -> tuple[float, str]:
    """Run one sfbench command in ``cwd``; returns (seconds, stdout). Stops on a non-zero exit."""
    t0 = time.perf_counter()
    proc = subprocess.run(SFBENCH + args, cwd=cwd, capture_output=True, text=True)
    took = time.perf_counter() - t0
    if proc.returncode not in (0, 3):
        sys.exit(f"{name} failed (exit {proc.returncode}): {proc.stderr.strip()[-400:]}")
    print(f"{name}: {took:.0f} s  (sfbench {' '.join(args)})", flush=True)
    return took, proc.stdout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", default="vita")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--keep", type=Path, help="work here and keep it (default: a temporary folder)")
    a = ap.parse_args()
    work = a.keep or Path(tempfile.mkdtemp(prefix="walkthrough-"))
    work.mkdir(parents=True, exist_ok=True)
    ckpt = work / "mine.safetensors"
    times = {}
    times["train"], _ = step("train", ["train", "--task", "push_cube", "--policy", a.policy, "--profile", "test",
                                       "--out", str(ckpt), "--data", str(work / "demos")], work)
    times["run"], _ = step("run", ["run", "--task", "push_cube", "--policy", a.policy, "--checkpoint", str(ckpt),
                                   "--profile", "test", "-c", "level0", "-c", "level2", "--seeds", "42,43,44",
                                   "--episodes", "20", "--workers", str(a.workers), "--results", str(work / "runs")],
                           work)
    times["table"], out = step("table", ["table", "--task", "push_cube", "--results", str(work / "runs"),
                                         "--reference", str(ROOT / "results" / "reference")], work)
    print(out)
    print(f"total: {sum(times.values()):.0f} s (" + ", ".join(f"{k} {v:.0f} s" for k, v in times.items()) + ")")
    if a.keep is None:
        shutil.rmtree(work)


if __name__ == "__main__":
    main()
