"""Episodes per second with 1 and 2 local Ray workers (same keys, fresh store each time).

    python benchmarks/ray_scaling.py [--episodes 12] [--task pick_cube] [--policy expert]
"""
from __future__ import annotations

import argparse
import tempfile
import time

import robustbench_sf  # noqa: F401
from robustbench_sf.run.runner import RunSpec, run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--episodes", type=int, default=12)
    ap.add_argument("--task", default="pick_cube")
    ap.add_argument("--policy", default="expert")
    args = ap.parse_args()
    rates = {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            spec = RunSpec(args.task, ("pos",), (args.policy,), (42,), args.episodes, "quick", results=tmp)
            t0 = time.perf_counter()
            run(spec, workers=workers, progress=False, backend="ray")
            rates[workers] = args.episodes / (time.perf_counter() - t0)
        print(f"{workers} Ray worker(s): {rates[workers]:.2f} episodes/s (incl. Ray start-up and worker warm-up)")
    print(f"scaling 2 vs 1 workers: {rates[2] / rates[1]:.2f}x")


if __name__ == "__main__":
    main()
