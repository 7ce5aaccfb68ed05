"""Policy inference latency: act() on one observation window (unpadded: ``inference_rows`` 1),
median and p90 over warm repeats, all policies in one process with the same torch thread count."""
from __future__ import annotations

import time
from typing import Sequence

import numpy as np
import torch

from robustbench_sf.protocol.profiles import get_profile
from robustbench_sf.registry import POLICIES


def random_window(policy, size: int, rng: np.random.Generator) -> dict:
    """One random observation window of ``policy``'s shapes at ``size`` px (latency does not depend
    on the values)."""
    return {"images": rng.integers(0, 256, (policy.n_obs_steps, size, size, 3), dtype=np.uint8),
            "states": rng.normal(size=(policy.n_obs_steps, 7)).astype(np.float32),
            "history": rng.normal(size=(policy.history_steps, 7)).astype(np.float32)}


def measure_latency(policies: Sequence[str], profile: str = "quick", repeats: int = 20, warmup: int = 3,
                    image_size: int | None = None, threads: int | None = None) -> list[dict]:
    """Untrained weights time exactly like trained ones (same architecture and step count)."""
    from robustbench_sf.api import kind_of
    from robustbench_sf.errors import SfbenchError
    from robustbench_sf.util import inputs

    inputs.positive_int(repeats, "--repeats")
    inputs.positive_int(threads, "--threads")
    inputs.image_size(image_size)
    for name in policies:
        if not kind_of(POLICIES.get(name, allow_import=True)).trainable:
            raise SfbenchError(f"latency times the networks of trainable policies; '{name}' has none")
    if threads:
        torch.set_num_threads(threads)
    prof = get_profile(profile)
    size = image_size or prof.image_size
    rng = np.random.default_rng(0)
    rows = []
    for name in policies:
        cls = POLICIES.get(name, allow_import=True)
        policy = cls(**prof.policy_overrides(cls))
        if hasattr(policy, "inference_rows"):
            policy.inference_rows = 1  # one window's latency, not a padded evaluation group's
        window = random_window(policy, size, rng)
        for _ in range(warmup):
            policy.act(window, rng)
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            policy.act(window, rng)
            times.append(1000 * (time.perf_counter() - t0))
        rows.append({"policy": name, "steps": policy.inference_steps, "median_ms": float(np.median(times)),
                     "p90_ms": float(np.percentile(times, 90)), "threads": torch.get_num_threads(),
                     "params_M": sum(p.numel() for p in policy.model.parameters()) / 1e6})
    from robustbench_sf.protocol.definition import current

    baseline = current().latency_baseline
    base = next((r["median_ms"] for r in rows if r["policy"] == baseline), None)
    for r in rows:
        r["x_baseline"] = r["median_ms"] / base if base else float("nan")
    return rows
