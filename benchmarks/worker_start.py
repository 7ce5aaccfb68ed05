"""Time from asking for evaluation workers to their being ready for an episode: ``spawn`` (a fresh
interpreter that imports torch, MuJoCo and robosuite) against the fork server the runner uses
(``robustbench_sf.util.processes``: the imports made once, each worker a fork of it).

    python benchmarks/worker_start.py [--workers 2] [--rounds 5]

Prints the median seconds per round for each start method and their ratio. The fork server's
first round includes its own start (the imports, once per run); later rounds are what each
replacement worker (after a crash, a hang or ``--recycle-after``) costs.
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import statistics
import time

from robustbench_sf.run.block import WORKER_PRELOAD, warm_worker
from robustbench_sf.util.processes import worker_context


def _ready(conn) -> None:
    warm_worker()
    conn.send("ready")


def rounds(ctx, workers: int, n: int) -> list[float]:
    """Seconds until ``workers`` new processes of ``ctx`` have made the worker imports, ``n`` times."""
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        pipes = [ctx.Pipe() for _ in range(workers)]
        procs = [ctx.Process(target=_ready, args=(child,)) for _, child in pipes]
        for p in procs:
            p.start()
        for parent, _ in pipes:
            assert parent.recv() == "ready"
        out.append(time.perf_counter() - t0)
        for p in procs:
            p.join()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    spawn = rounds(mp.get_context("spawn"), args.workers, args.rounds)
    fork = rounds(worker_context(WORKER_PRELOAD), args.workers, args.rounds)
    med_spawn, med_fork = statistics.median(spawn), statistics.median(fork)
    print(f"{args.workers} workers ready, median of {args.rounds} rounds:")
    print(f"  spawn        {med_spawn:6.2f} s  (rounds: {', '.join(f'{x:.2f}' for x in spawn)})")
    listed = ", ".join(f"{x:.2f}" for x in fork)
    print(f"  fork server  {med_fork:6.2f} s  (rounds: {listed}; the first starts the server)")
    print(f"  ratio spawn / fork server: {med_spawn / med_fork:.0f}x")


if __name__ == "__main__":
    main()
