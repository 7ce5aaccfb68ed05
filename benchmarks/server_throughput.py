"""Requests per second a policy server answers with 1, 2 and 4 client workers, one request at a
time (``--max-batch 1``, the old behaviour) against batched (``--max-batch 16``), side by side in
one run.

    python benchmarks/server_throughput.py [--policy fm_dit] [--seconds 10] [--profile quick]

The server is `sfbench serve` in its own process (one torch thread); each client is its own
process (as `sfbench run --policy remote --workers N` runs them), sending act requests with a
random window of the profile's size back to back for ``--seconds``. Untrained weights (the time
does not depend on them). Prints req/s per (clients, max-batch) and the batched/unbatched ratio.
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

import robustbench_sf  # noqa: F401
from robustbench_sf.protocol.profiles import get_profile
from robustbench_sf.registry import POLICIES
from robustbench_sf.train.checkpoint import save_policy


def client(address: str, size: int, seconds: float, out, wire: str = "sfbench") -> None:
    from robustbench_sf.tools.latency import random_window
    if wire == "openpi":
        from robustbench_sf.policies.openpi import OpenpiPolicy as Client
    elif wire == "vla-eval":
        from robustbench_sf.policies.vla_eval import VlaEvalPolicy as Client
    else:
        from robustbench_sf.policies.remote import RemotePolicy as Client

    policy = Client(address)
    rng = np.random.default_rng(os.getpid())
    window = random_window(policy, size, rng)
    # a vla-eval server answers an episode's first observation with a new chunk and later ones from
    # it: each request starts an episode, so that every request is one forward pass, as on the others
    fresh = policy.reset if wire == "vla-eval" else (lambda: None)
    fresh()
    policy.act(window, rng)  # warm
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        fresh()
        policy.act(window, rng)
        n += 1
    out.put(n / (time.perf_counter() - t0))


def measure(path: Path, name: str, size: int, clients: int, max_batch: int, seconds: float,
            wire: str = "sfbench") -> float:
    """Total req/s of ``clients`` client processes against `sfbench serve --wire WIRE` in its own process."""
    proc = subprocess.Popen([sys.executable, "-m", "robustbench_sf.cli", "serve", "--policy", name, "--checkpoint",
                             str(path), "--port", "0", "--max-batch", str(max_batch), "--wire", wire],
                            stdout=subprocess.PIPE, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    try:
        line = proc.stdout.readline()  # "serving NAME (CKPT) on ADDRESS[ (openpi wire)]"
        address = line.split(" on ", 1)[1].split()[0]
        ctx = mp.get_context("spawn")
        out = ctx.Queue()
        procs = [ctx.Process(target=client, args=(address, size, seconds, out, wire)) for _ in range(clients)]
        for p in procs:
            p.start()
        rates = [out.get() for _ in procs]
        for p in procs:
            p.join()
        return float(sum(rates))
    finally:
        proc.kill()
        proc.wait()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", default="fm_dit")
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--profile", default="quick")
    args = ap.parse_args()
    torch.set_num_threads(1)
    prof = get_profile(args.profile)
    cls = POLICIES.get(args.policy)
    torch.manual_seed(0)
    path = save_policy(cls(**prof.policy_overrides(cls)), Path(tempfile.mkdtemp()) / f"{args.policy}.safetensors",
                       train_meta={"image_size": prof.image_size})
    print(f"{args.policy}, profile {args.profile} ({prof.image_size} px), {args.seconds:g} s per cell, req/s")
    print(f"{'clients':>7s} {'max-batch 1':>12s} {'max-batch 16':>13s} {'ratio':>6s}")
    for n in (1, 2, 4):
        one = measure(path, args.policy, prof.image_size, n, 1, args.seconds)
        many = measure(path, args.policy, prof.image_size, n, 16, args.seconds)
        print(f"{n:7d} {one:12.1f} {many:13.1f} {many / one:6.2f}")


if __name__ == "__main__":
    main()
