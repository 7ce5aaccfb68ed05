"""One command for a task's part of the paper: demos -> train every policy -> run every condition ->
tables and a plot. Every stage skips what is done and resumes what was interrupted."""
from __future__ import annotations

import time
from pathlib import Path
from typing import Sequence

from robustbench_sf.analysis.render import to_latex, to_markdown
from robustbench_sf.analysis.tables import build_table
from robustbench_sf.api import kind_of
from robustbench_sf.protocol.conditions import read_current
from robustbench_sf.protocol.definition import current
from robustbench_sf.protocol.profiles import get_profile
from robustbench_sf.registry import POLICIES
from robustbench_sf.run.runner import RunSpec, run
from robustbench_sf.train.training import (
    default_checkpoint,
    default_demo_dir,
    epochs_left,
    make_default_demos,
    protocol_policies,
    train_policy,
)


def _train_one(name: str, task: str, profile: str) -> tuple[str, float]:
    """One training job in its own (spawned) process, one torch thread: two of these side by side
    use both cores better than one job with two threads (``benchmarks/train_throughput.py``)."""
    import torch
    torch.set_num_threads(1)
    t = time.perf_counter()
    train_policy(name, task, profile, progress=False)
    return name, time.perf_counter() - t


def train_all(policies: Sequence[str], task: str, profile: str, jobs: int = 2, progress: bool = True,
              log=print) -> dict[str, float]:
    """Train every policy (each resumes; a finished one returns at once), ``jobs`` at a time in
    spawned processes (1: in this process, with a progress bar). Returns seconds per policy."""
    prof = get_profile(profile)
    policies = [p for p in policies if kind_of(POLICIES.get(p)).trainable]  # scripted ones need none
    # once, before any job: parallel jobs must not race for it
    make_default_demos(task, profile, progress=progress, workers=max(jobs, 1))
    timings = {}
    if jobs <= 1 or len(policies) <= 1:
        for name in policies:
            t = time.perf_counter()
            train_policy(name, task, profile, progress=progress)
            timings[name] = time.perf_counter() - t
            log(f"trained {name}: {default_checkpoint(task, name, profile)} ({timings[name]:.0f} s)")
        return timings
    import os
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    from robustbench_sf.util.processes import worker_context, worker_started

    log(f"training {len(policies)} policies on {task}, {jobs} jobs at a time (one thread each)")
    t0 = time.perf_counter()
    with ProcessPoolExecutor(jobs, mp_context=worker_context(["robustbench_sf.train.training"]),
                             initializer=worker_started, initargs=(dict(os.environ), os.getpid())) as pool:
        pending = {pool.submit(_train_one, name, task, profile): name for name in policies}
        while pending:
            done, _ = wait(pending, timeout=30 if progress else None, return_when=FIRST_COMPLETED)
            for fut in done:
                name, seconds = fut.result()
                del pending[fut]
                timings[name] = seconds
                log(f"trained {name}: {default_checkpoint(task, name, profile)} ({seconds:.0f} s)")
            if not done and pending:  # a line every 30 s from the jobs' epoch logs
                log(f"training ({time.perf_counter() - t0:.0f} s): " + ", ".join(
                    f"{name} {_epochs_done(task, name, profile)}/{prof.epochs_for(name)} epochs"
                    for name in pending.values()))
    return timings


def _epochs_done(task: str, name: str, profile: str) -> int:
    """Finished epochs of a training job, from its checkpoint's epoch log (0 before the first)."""
    import json

    ckpt = default_checkpoint(task, name, profile)
    log_path = ckpt.with_name(ckpt.stem + ".log.jsonl")
    try:
        lines = log_path.read_text().splitlines()
        return max((json.loads(line)["epoch"] + 1 for line in lines if line.strip()), default=0)
    except (OSError, ValueError, KeyError):
        return 0


def reproduce(task: str, profile: str = "quick", policies: Sequence[str] | None = None,
              conditions: Sequence[str] | None = None, episodes: int | None = None, workers: int = 1,
              results: str | Path = "results/runs", out_dir: str | Path = "results", progress: bool = True,
              log=print, batch: int = 10, train_jobs: int = 1) -> dict:
    """demos -> train (``train_jobs`` at a time) -> evaluate (``workers`` processes, ``batch``
    episodes in lockstep each) -> tables and a plot. Returns files written and stage times (s)."""
    prof = get_profile(profile)
    proto = current()
    policies = list(policies or protocol_policies())
    conditions = list(conditions or proto.conditions)
    episodes = episodes or prof.eval_episodes
    t0 = time.perf_counter()
    spec = RunSpec(task, tuple(conditions), tuple(policies), tuple(prof.eval_seeds), episodes, profile,
                   results=str(results), batch=batch)
    line, est = eta_line(spec, policies, workers, train_jobs, progress)
    log(line)
    timings = {f"train {k}": v for k, v in train_all(policies, task, profile, train_jobs, progress, log).items()}
    t = time.perf_counter()
    summary = run(spec, workers=workers, progress=progress)
    timings["evaluate"] = time.perf_counter() - t
    timings["evaluate (estimated upper bound)"] = est["evaluate"]
    log(f"{summary['ran']} episodes run, {summary['skipped']} already in {results}")
    frame, _ = read_current(results, task=task, policy=list(policies))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for kind, _ in proto.report:
        if not any(c in conditions for c in _kind_conditions(kind)):
            continue
        tab = build_table(frame, task, kind, expected=episodes * len(prof.eval_seeds))
        for suffix, text in ((".md", to_markdown(tab, ci=True)), (".tex", to_latex(tab))):
            path = out_dir / f"{task}_{profile}_{kind}{suffix}"
            path.write_text(text + "\n")
            written.append(path)
    from robustbench_sf.analysis.plots import plot_success
    written.append(plot_success(frame, task, out_dir / f"{task}_{profile}_success.png"))
    timings["total"] = time.perf_counter() - t0
    return {"demos": str(default_demo_dir(task, profile)), "run": summary, "files": [str(p) for p in written],
            "timings": timings}


def eta_line(spec: RunSpec, policies: Sequence[str], workers: int, train_jobs: int,
             progress: bool = True) -> tuple[str, dict]:
    """Demos made (if missing), then one line: what is left to train and to run, and the measured
    estimate of how long it takes (``robustbench_sf.tools.estimate``). Returns (line, estimate)."""
    import json

    from robustbench_sf.tools.estimate import estimate, fmt_duration
    prof = get_profile(spec.profile)
    data = make_default_demos(spec.task, spec.profile, progress=progress, workers=max(workers, train_jobs))
    windows = sum(e["length"] for e in json.loads((data / "meta.json").read_text())["episodes"])
    to_train = {}
    for name in policies:
        cls = POLICIES.get(name)
        if not kind_of(cls).trainable:
            continue
        ckpt = default_checkpoint(spec.task, name, spec.profile)
        left = epochs_left(ckpt, cls, prof.policy_overrides(cls), prof.epochs_for(name))
        if left > 0:
            to_train[name] = left * max(1, windows // prof.batch_size)
    # a policy still to train runs every episode (a new checkpoint); a trained one only those not stored yet
    per_policy = {name: len(spec.conditions) * len(spec.seeds) * spec.episodes for name in policies}
    trained = tuple(name for name in policies if name not in to_train)
    if trained:
        from dataclasses import replace

        from robustbench_sf.run.runner import plan
        store = spec.store
        missing = [j.policy for j in plan(replace(spec, policies=trained))
                   if store.status(j.key(spec.task)) in ("missing", "corrupt")]
        per_policy.update({name: missing.count(name) for name in trained})
    to_run = sum(per_policy.values())
    est = estimate(spec.task, spec.profile, to_train, policies, per_policy, spec.batch,
                   workers, train_jobs, conditions=spec.conditions, block=min(spec.batch, spec.episodes))
    return (f"plan: train {len(to_train)} of {len(policies)} policies, run {to_run} episodes "
            f"({_plural(sum(n > 0 for n in per_policy.values()), 'policy', 'policies')}; the rest are stored); "
            f"estimate: training {fmt_duration(est['train']) if to_train else 'nothing'}"
            + "".join(sorted({f" + {stage}" for n in to_train
                              if (stage := getattr(POLICIES.get(n), "extra_training_stage", None))}))
            + (f", evaluation at most {fmt_duration(est['evaluate'])}" if to_run else ", evaluation nothing")
            + " (measured on this machine just now)"), est


def _plural(n: int, one: str, many: str) -> str:
    return f"{n} {one if n == 1 else many}"


def _kind_conditions(kind: str) -> list[str]:
    from robustbench_sf.protocol.definition import get_layout
    return [c for c, _ in get_layout(kind).columns]
