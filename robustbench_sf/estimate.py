"""What a reproduction will cost, measured before it starts (printed up front by ``reproduce``).

Training: each policy still to train is timed for a few optimiser steps on a random batch of the
profile's shapes, times its planned steps (epochs x demo windows / batch) left, divided over the
training jobs. SlotFlow's CFM distillation stage is not included (its own loop, ~as long again).
Evaluation: an episode costs the task's horizon in env steps (timed on the task) plus horizon /
n_action_steps act() calls (timed once), the act() time divided by the batch for policies that
batch (one call answers the whole batch), all divided over the workers. Episodes that succeed stop
early, so the evaluation figure is an upper bound; the batching gain is optimistic for the
100-step diffusion policies (docs/results/performance.md).
"""
from __future__ import annotations

import time
from typing import Sequence

import numpy as np
import torch

from robustbench_sf.profiles import get_profile
from robustbench_sf.registry import POLICIES


def random_training_windows(policy, batch: int, size: int) -> dict:
    """A random training batch of ``policy``'s window shapes at ``size`` px (the compute of a step
    does not depend on the values)."""
    c, r = policy.config, np.random.default_rng(0)
    return {"images": r.integers(0, 256, (batch, c.n_obs_steps, size, size, 3), dtype=np.uint8),
            "states": r.uniform(-1, 1, (batch, c.n_obs_steps, 7)).astype(np.float32),
            "history": r.uniform(-1, 1, (batch, c.history_steps, 7)).astype(np.float32),
            "future": r.uniform(-1, 1, (batch, c.horizon, 7)).astype(np.float32)}


def _train_step_seconds(policy, prof, steps: int = 2) -> float:
    windows = random_training_windows(policy, prof.batch_size, prof.image_size)
    model = policy.model.train()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    times = []
    for i in range(steps + 1):
        t0 = time.perf_counter()
        loss, _ = model.loss(policy.train_batch(windows))
        opt.zero_grad()
        loss.backward()
        opt.step()
        if i:
            times.append(time.perf_counter() - t0)
    model.eval()
    return float(np.median(times))


def _act_seconds(policy, size: int) -> float:
    from robustbench_sf.latency import random_window

    r = np.random.default_rng(0)
    window = random_window(policy, size, r)
    policy.act(window, r)
    t0 = time.perf_counter()
    policy.act(window, r)
    return time.perf_counter() - t0


def estimate(task: str, profile: str, to_train: dict[str, int], policies: Sequence[str], episodes: int,
             batch: int = 10, workers: int = 1, train_jobs: int = 1) -> dict:
    """``to_train``: policy -> optimiser steps left. ``episodes``: episodes to run per policy.
    Returns seconds {train, evaluate, total} and per-policy parts."""
    from robustbench_sf.demos import make_task
    from robustbench_sf.seeding import EpisodeStreams

    prof = get_profile(profile)
    torch.set_num_threads(1)
    train = {}
    for name, steps in to_train.items():
        cls = POLICIES.get(name)
        torch.manual_seed(0)
        train[name] = _train_step_seconds(cls(**prof.policy_overrides(cls)), prof) * steps
    env = make_task(task, image_size=prof.image_size).make_env()
    env.reset(EpisodeStreams(0, task, "level0", 0).scene())
    obs = env.observe(privileged=False)
    hold = np.concatenate([obs["state"][:6], [1.0]]).astype(np.float32)
    t0 = time.perf_counter()
    for _ in range(20):
        env.step(hold, privileged=False)
    env_step = (time.perf_counter() - t0) / 20
    horizon = env.config.horizon
    env.close()
    evaluate = {}
    for name in policies:
        cls = POLICIES.get(name)
        if not getattr(cls, "trainable", False):
            evaluate[name] = episodes * horizon * env_step
            continue
        policy = cls(**prof.policy_overrides(cls))
        per_act = _act_seconds(policy, prof.image_size) / (batch if policy.batches else 1)
        evaluate[name] = episodes * horizon * (env_step + per_act / policy.n_action_steps)
    t_train = sum(train.values()) / max(1, min(train_jobs, len(train) or 1))
    t_eval = sum(evaluate.values()) / workers
    return {"train": t_train, "evaluate": t_eval, "total": t_train + t_eval, "train_parts": train,
            "evaluate_parts": evaluate}


def fmt_duration(seconds: float) -> str:
    m = int(round(seconds / 60))
    return f"{m // 60} h {m % 60:02d} min" if m >= 60 else f"{max(m, 1)} min"
