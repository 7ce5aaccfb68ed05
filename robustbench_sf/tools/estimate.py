"""What a reproduction will cost, measured before it starts (printed up front by ``reproduce``).

Training: each policy still to train is timed for a few optimiser steps on a random batch of the
profile's shapes, times its planned steps (epochs x demo windows / batch) left, divided over the
training jobs. SlotFlow's CFM distillation stage is not included (its own loop, ~as long again).
Evaluation: the runner's own lockstep loop is timed for a few rounds on this machine (a block of
envs as large as the run's, the policy's batched call, the condition's perturbations and
rendering), and every episode is charged its start (hooks, reset, first frame) and the task's full
horizon (failures run to it; successes stop early, so the figure is an upper bound), plus each
worker building its envs once; all divided over the workers, plus the workers' start-up (timed in
a fresh process) each time they start or are recycled. ``benchmarks/eta_accuracy.py``
compares the figure with a timed run.
"""
from __future__ import annotations

import time
from typing import Mapping, Sequence

import numpy as np
import torch

from robustbench_sf.api import kind_of
from robustbench_sf.protocol.profiles import get_profile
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


def _rollout_seconds(task: str, policy, condition: str, block: int, size: int,
                     rounds: int = 2) -> tuple[float, float, float]:
    """Time the runner's own lockstep loop (as ``episode.run_episodes``): ``block`` envs at
    ``size`` px under ``condition``, the policy asked once per round for the whole block
    (``act_batch``), ``rounds`` rounds after a warm-up. Returns seconds (per env step of one
    episode, its share of the policy call included; per episode start: perturbation hooks, reset,
    first frame; per env built). Untrained weights
    compute exactly what trained ones do, and their wild actions make contact-heavy steps."""
    from robustbench_sf.protocol.conditions import get_condition
    from robustbench_sf.rollout.episode import Rollout
    from robustbench_sf.rollout.seeding import EpisodeStreams
    from robustbench_sf.train.demos import make_task

    builds, envs = [], []
    for _ in range(max(block, 2)):  # the first build also pays one-time set-up (GL): time the others
        t0 = time.perf_counter()
        envs.append(make_task(task, image_size=size).make_env())
        builds.append(time.perf_counter() - t0)
    perturbations = get_condition(condition).build()
    rollouts = [Rollout(env, policy, EpisodeStreams(0, task, condition, i), perturbations, stop_on_success=False)
                for i, env in enumerate(envs[:block])]
    t0 = time.perf_counter()
    for r in rollouts:
        r.start()
    start = (time.perf_counter() - t0) / block
    steps, elapsed = 0, 0.0
    for i in range(rounds + 1):
        t0, before = time.perf_counter(), sum(r.steps for r in rollouts)
        asking = [(r, w) for r in rollouts if not r.done and (w := r.advance()) is not None]
        if not asking:
            break
        chunks = policy.act_batch([w for _, w in asking], [r.rng for r, _ in asking])
        for (r, _), chunk in zip(asking, chunks):
            r.give(chunk)
        if i:  # round 0 is the warm-up (first call, one step)
            steps += sum(r.steps for r in rollouts) - before
            elapsed += time.perf_counter() - t0
    for r in rollouts:
        if not r.done:
            r.episode.end()
    for env in envs:
        env.close()
    return elapsed / max(steps, 1), start, float(np.median(builds[1:]))


def worker_start_seconds() -> float:
    """Seconds a fresh evaluation worker spends before its first episode (interpreter, torch,
    MuJoCo and robosuite imports: ``block.warm_worker``), timed in a new process."""
    import subprocess
    import sys

    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "from robustbench_sf.run.block import warm_worker; warm_worker()"],
                   check=True, capture_output=True)
    return time.perf_counter() - t0


def estimate(task: str, profile: str, to_train: dict[str, int], policies: Sequence[str],
             episodes: int | Mapping[str, int], batch: int = 10, workers: int = 1, train_jobs: int = 1,
             conditions: Sequence[str] = (), block: int | None = None) -> dict:
    """``to_train``: policy -> optimiser steps left. ``episodes``: episodes to run per policy (one
    count for all, or policy -> count: a resumed run's missing ones), in blocks of ``block`` (default
    ``batch``) under ``conditions`` (the step is timed on the last, usually the most perturbed;
    none given: the protocol's default condition).
    Returns seconds {train, evaluate, total} and per-policy parts."""
    from robustbench_sf.protocol.definition import default_condition

    prof = get_profile(profile)
    conditions = list(conditions) or [default_condition()]
    counts = {name: episodes.get(name, 0) if isinstance(episodes, Mapping) else episodes for name in policies}
    policies = [name for name in policies if counts[name] > 0]
    torch.set_num_threads(1)
    train = {}
    for name, steps in to_train.items():
        cls = POLICIES.get(name)
        torch.manual_seed(0)
        train[name] = _train_step_seconds(cls(**prof.policy_overrides(cls)), prof) * steps
    evaluate, horizon = {}, None
    for name in policies:
        cls = POLICIES.get(name)
        policy = cls(**prof.policy_overrides(cls)) if kind_of(cls).trainable else cls()
        n = counts[name]
        b = max(1, min(block or batch, n)) if kind_of(policy).batches else 1
        step, start, build = _rollout_seconds(task, policy, list(conditions)[-1], b, prof.image_size)
        if horizon is None:
            from robustbench_sf.train.demos import make_task
            horizon = make_task(task).config.horizon
        # every episode to the horizon (failures do), plus each worker building its envs once
        evaluate[name] = n * (start + horizon * step) + min(workers, n) * b * build
    t_train = sum(train.values()) / max(1, min(train_jobs, len(train) or 1))
    t_eval = sum(evaluate.values()) / workers
    if evaluate:  # the workers start side by side, again after each RECYCLE_AFTER episodes
        from robustbench_sf.run.runner import RunSpec
        per_worker = sum(counts[name] for name in evaluate) / workers
        t_eval += worker_start_seconds() * (1 + int(per_worker // (RunSpec.recycle_after or per_worker + 1)))
    return {"train": t_train, "evaluate": t_eval, "total": t_train + t_eval, "train_parts": train,
            "evaluate_parts": evaluate}


def fmt_duration(seconds: float) -> str:
    m = int(round(seconds / 60))
    return f"{m // 60} h {m % 60:02d} min" if m >= 60 else f"{max(m, 1)} min"
