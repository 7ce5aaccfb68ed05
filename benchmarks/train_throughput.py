"""Is data loading a bottleneck? Training steps/s with real batches from the demo dataset vs the
same batch repeated in memory (no loading at all), plus the loading time alone.

    python benchmarks/train_throughput.py [--data data/demos/close_box_quick] [--policy a2a] [--steps 20]
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

import robustbench_sf  # noqa: F401
from robustbench_sf.policies.nn.normalizer import MinMaxNormalizer
from robustbench_sf.data import DemoDataset
from robustbench_sf.profiles import get_profile
from robustbench_sf.registry import POLICIES


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", default="data/demos/close_box_quick")
    ap.add_argument("--policy", default="a2a")
    ap.add_argument("--profile", default="quick")
    ap.add_argument("--steps", type=int, default=20)
    args = ap.parse_args()
    prof = get_profile(args.profile)
    cls = POLICIES.get(args.policy)
    policy = cls(**prof.policy_overrides(cls))
    c = policy.config
    ds = DemoDataset(args.data, c.n_obs_steps, c.history_steps, c.horizon)
    policy.action_norm, policy.state_norm = MinMaxNormalizer.fit(ds.actions), MinMaxNormalizer.fit(ds.states)
    model = policy.model.train()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    rng = np.random.default_rng(0)
    bs = prof.batch_size

    def step(batch):
        loss, _ = model.loss(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()

    fixed = policy.to_batch(ds.batch(rng.integers(len(ds), size=bs)))
    for _ in range(3):
        step(fixed)
    load_times, real, repeated = [], [], []
    for _ in range(args.steps):
        t0 = time.perf_counter()
        batch = policy.to_batch(ds.batch(rng.integers(len(ds), size=bs)))
        t1 = time.perf_counter()
        step(batch)
        t2 = time.perf_counter()
        step(fixed)
        t3 = time.perf_counter()
        load_times.append(t1 - t0)
        real.append(t2 - t0)
        repeated.append(t3 - t2)
    med = statistics.median
    print(f"{args.policy} on {args.data} ({len(ds)} windows, batch {bs}, {torch.get_num_threads()} threads)")
    print(f"  real data      : {1 / med(real):7.2f} steps/s ({bs / med(real):7.1f} samples/s)")
    print(f"  repeated batch : {1 / med(repeated):7.2f} steps/s")
    print(f"  loading alone  : {1000 * med(load_times):7.2f} ms per batch")
    print(f"  ratio real / repeated = {med(repeated) / med(real):.3f} (1.0 = loading costs nothing)")


if __name__ == "__main__":
    main()
