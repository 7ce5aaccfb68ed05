"""Training steps/s per policy, before/after in one run: AdamW's multi-tensor kernel (the old
default) vs its fused kernel (the default now), at 1 torch thread, and the fused kernel at 2
threads (one job using both cores, against two one-thread jobs side by side).

    python benchmarks/train_throughput.py [--policies a2a,fm_dit] [--steps 8] [--data DIR]

Batches are random tensors of the profile's shapes (the compute does not depend on the values); with
``--data`` a demo dataset's real batches are also timed, to show whether loading costs anything.
Each figure is the median step time over ``--steps`` steps after 2 warm-up steps (optimiser and
EMA update included, as in ``sfbench train``).
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

import robustbench_sf  # noqa: F401
from robustbench_sf.protocol.profiles import get_profile
from robustbench_sf.registry import POLICIES
from robustbench_sf.tools.estimate import random_training_windows
from robustbench_sf.train.ema import EMA

DEFAULT_POLICIES = "a2a,vita,fm_dit,ddpm_dit,score_unet"


def step_time(name: str, prof, fused: bool, threads: int, steps: int, batches=None) -> float:
    """Median seconds per optimiser step."""
    torch.set_num_threads(threads)
    cls = POLICIES.get(name)
    torch.manual_seed(0)
    policy = cls(**prof.policy_overrides(cls))
    model = policy.model.train()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4, fused=fused or None)
    ema = EMA(model, power=0.75)
    fixed = policy.train_batch(random_training_windows(policy, prof.batch_size, prof.image_size))
    times = []
    for i in range(steps + 2):
        t0 = time.perf_counter()
        batch = policy.train_batch(batches(policy)) if batches else fixed
        loss, _ = model.loss(batch)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        ema.update(model)
        if i >= 2:
            times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policies", default=DEFAULT_POLICIES)
    ap.add_argument("--profile", default="quick")
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--data", default=None, help="a demo dataset: also time real batches (fused, 1 thread)")
    args = ap.parse_args()
    prof = get_profile(args.profile)
    print(f"profile {args.profile}: {prof.image_size} px, batch {prof.batch_size}; steps/s (median of {args.steps})")
    print(f"{'policy':12s} {'foreach 1t':>10s} {'fused 1t':>9s} {'x':>5s} {'fused 2t':>9s} {'2t/1t':>6s}"
          + (f" {'real data':>9s}" if args.data else ""))
    loader = None
    if args.data:
        from robustbench_sf.train.data import DemoDataset
        cache: dict = {}
        rng = np.random.default_rng(0)

        def loader(policy):
            c = policy.config
            key = (c.n_obs_steps, c.history_steps, c.horizon)
            if key not in cache:
                cache[key] = DemoDataset(args.data, *key)
            ds = cache[key]
            return ds.batch(rng.integers(len(ds), size=prof.batch_size))
    for name in args.policies.split(","):
        old = step_time(name, prof, False, 1, args.steps)
        new = step_time(name, prof, True, 1, args.steps)
        two = step_time(name, prof, True, 2, args.steps)
        line = f"{name:12s} {1 / old:10.2f} {1 / new:9.2f} {old / new:5.2f} {1 / two:9.2f} {new / two:6.2f}"
        if loader:
            line += f" {1 / step_time(name, prof, True, 1, args.steps, loader):9.2f}"
        print(line)
    print("two one-thread jobs side by side give 2x the one-thread rate in total when the cores are free; "
          "one job at 2 threads gives 2t/1t x.")


if __name__ == "__main__":
    main()
