"""SlotFlow's cost over A2A, measured in one process with the same thread count.

    python benchmarks/slotflow_overhead.py [--profile quick] [--repeats 30] [--threads 1]

Prints act() medians (a2a, slotflow, slotflow_no_crop) and ratios to a2a, the CFM's encode() alone
(cascade and single stage), and one stage-2 training step with the frozen CFM's features cached
(what the training loop does) vs recomputed every step. Calls are interleaved across the variants
so that machine noise hits them alike.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import torch

import robustbench_sf  # noqa: F401
from robustbench_sf.protocol.profiles import get_profile
from robustbench_sf.registry import POLICIES


def timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return 1000 * (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--profile", default="quick")
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--batch", type=int, default=32)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    prof = get_profile(args.profile)
    rng = np.random.default_rng(0)
    names = ["a2a", "slotflow", "slotflow_no_crop"]
    policies = {n: POLICIES.get(n)(**prof.policy_overrides(POLICIES.get(n))) for n in names}
    size, n_obs = prof.image_size, prof.n_obs_steps
    window = {"images": rng.integers(0, 256, (n_obs, size, size, 3), dtype=np.uint8),
              "states": rng.normal(size=(n_obs, 7)).astype(np.float32),
              "history": rng.normal(size=(8, 7)).astype(np.float32)}
    cfm = policies["slotflow"].model.cfm
    frame = torch.as_tensor(window["images"][-1:])
    calls = {f"act {n}": (lambda p=p: p.act(window, rng)) for n, p in policies.items()}
    calls["cfm encode (cascade)"] = lambda: cfm.encode(frame, crop=True)
    calls["cfm encode (single stage)"] = lambda: cfm.encode(frame, crop=False)
    times: dict[str, list[float]] = {k: [] for k in calls}
    for k, fn in calls.items():  # warm-up
        fn(), fn()
    for _ in range(args.repeats):
        for k, fn in calls.items():
            times[k].append(timed(fn))
    base = np.median(times["act a2a"])
    print(f"profile {args.profile}, {size} px, {torch.get_num_threads()} thread(s), median of {args.repeats}")
    for k, v in times.items():
        print(f"  {k:28s} {np.median(v):8.2f} ms   x a2a act: {np.median(v) / base:5.2f}")

    sf = policies["slotflow"]
    b = args.batch
    windows = {"images": rng.integers(0, 256, (b, n_obs, size, size, 3), dtype=np.uint8),
               "states": rng.normal(size=(b, n_obs, 7)).astype(np.float32),
               "history": rng.normal(size=(b, 8, 7)).astype(np.float32),
               "future": rng.normal(size=(b, 8, 7)).astype(np.float32)}
    batch = sf.to_batch(windows)
    model = sf.model.train()
    opt = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-4)
    with torch.no_grad():
        cached = {**batch, "cfm": model.cfm_features(batch["images"])}

    def step(x):
        loss, _ = model.loss(x)
        opt.zero_grad()
        loss.backward()
        opt.step()

    steps = {"stage-2 step, CFM cached": lambda: step(cached), "stage-2 step, CFM live": lambda: step(batch)}
    st: dict[str, list[float]] = {k: [] for k in steps}
    for _ in range(max(3, args.repeats // 6)):
        for k, fn in steps.items():
            st[k].append(timed(fn))
    cached_ms = np.median(st["stage-2 step, CFM cached"])
    print(f"batch {b}:")
    for k, v in st.items():
        print(f"  {k:28s} {np.median(v):8.1f} ms   x cached: {np.median(v) / cached_ms:5.2f}")


if __name__ == "__main__":
    main()
