"""act() latency in-process vs through the policy server (`sfbench serve` in another process, TCP on
localhost), per policy, side by side in one run.

    python benchmarks/remote_latency.py [--policies a2a,fm_dit] [--repeats 30] [--profile quick]

Untrained networks at the profile's widths and image size (the latency does not depend on the
weights), one torch thread on each side. Prints median and p90 ms and the round trip's overhead.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

import robustbench_sf  # noqa: F401
from robustbench_sf.policies.remote import RemotePolicy
from robustbench_sf.protocol.profiles import get_profile
from robustbench_sf.registry import POLICIES
from robustbench_sf.tools.latency import random_window
from robustbench_sf.train.checkpoint import load_policy, save_policy


def timed(policy, w, repeats: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    for _ in range(3):
        policy.act(w, rng)
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        policy.act(w, rng)
        out.append(1000 * (time.perf_counter() - t0))
    return np.array(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policies", default="a2a,fm_dit")
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--profile", default="quick")
    args = ap.parse_args()
    torch.set_num_threads(1)
    prof = get_profile(args.profile)
    tmp = Path(tempfile.mkdtemp(prefix="sfbench_remote_"))
    print(f"profile {args.profile} ({prof.image_size} px), {args.repeats} calls, ms")
    print(f"{'policy':10s} {'in-process':>11s} {'remote':>8s} {'overhead':>9s} {'p90 in':>7s} {'p90 remote':>10s}")
    for name in args.policies.split(","):
        cls = POLICIES.get(name)
        torch.manual_seed(0)
        path = save_policy(cls(**prof.policy_overrides(cls)), tmp / f"{name}.safetensors",
                           train_meta={"image_size": prof.image_size})
        local = load_policy(path)
        proc = subprocess.Popen([sys.executable, "-m", "robustbench_sf.cli", "serve", "--policy", name,
                                 "--checkpoint", str(path), "--port", "0"], stdout=subprocess.PIPE, text=True,
                                env={**os.environ, "OMP_NUM_THREADS": "1"})
        try:
            address = proc.stdout.readline().split()[-1]
            remote = RemotePolicy(address)
            w = random_window(local, prof.image_size, np.random.default_rng(0))
            a, b = timed(local, w, args.repeats), timed(remote, w, args.repeats)
        finally:
            proc.kill()
            proc.wait()
        print(f"{name:10s} {np.median(a):11.1f} {np.median(b):8.1f} {np.median(b) - np.median(a):9.1f} "
              f"{np.percentile(a, 90):7.1f} {np.percentile(b, 90):10.1f}")


if __name__ == "__main__":
    main()
