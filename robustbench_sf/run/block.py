"""One block of episodes in this process: what each evaluation worker (local or Ray) runs.

The worker caches its envs (one per episode slot of a block), policies (one per checkpoint) and
condition perturbations, runs the block with one torch thread, and stores or returns the records.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from robustbench_sf.api import kind_of
from robustbench_sf.store.record import with_run_fields

if TYPE_CHECKING:
    from robustbench_sf.run.spec import Job, RunSpec

_CACHE: dict = {}


WORKER_PRELOAD = ("robustbench_sf.rollout.episode",
                  "robustbench_sf.train.checkpoint",  # torch, safetensors
                  "robustbench_sf.train.demos")  # mujoco, robosuite through the task registry
"""A worker's slow imports: the fork server makes them once for every worker of the run."""


def warm_worker() -> None:
    """A new worker's slow imports not preloaded, before its first episode's clock starts."""
    import importlib

    for name in WORKER_PRELOAD:
        importlib.import_module(name)


def _policy_for(job: Job, device: str = "cpu"):
    from robustbench_sf.registry import POLICIES
    from robustbench_sf.train.checkpoint import load_policy

    pkey = (job.source or job.policy, job.checkpoint_path, job.action_steps)
    if pkey not in _CACHE:
        cls = POLICIES.get(job.source or job.policy, allow_import=True)
        if job.checkpoint_path is None:
            policy = cls()
        elif kind_of(cls).trainable:
            policy = load_policy(job.checkpoint_path, expect=job.policy, device=device)
        else:
            policy = cls.from_checkpoint(job.checkpoint_path)
        if job.action_steps is not None:  # an evaluation setting (``--action-steps``): this instance only
            policy.n_action_steps = int(job.action_steps)
        _CACHE[pkey] = policy
    return _CACHE[pkey]


def _env(spec: RunSpec, size: int, slot: int):
    """This worker's ``slot``-th env for the task at ``size`` px (one per episode of a batch)."""
    from robustbench_sf.train.demos import make_task

    ekey = ("env", spec.task, size, slot)
    if ekey not in _CACHE:
        _CACHE[ekey] = make_task(spec.task, image_size=size).make_env()
    return _CACHE[ekey]


EVAL_TORCH_THREADS = 1
"""Torch threads while a block runs, in every worker and backend (the caller's setting is restored
in-process). One thread: records then do not depend on the worker count or the machine's cores, and
N workers do not fight over the cores (two default-threaded workers beside other jobs ran test-profile
episodes 2.5-5x slower than one-threaded ones, measured here)."""


def run_block(spec: RunSpec, block: list[Job], write: list[bool] | None = None, store_here: bool = True) -> list[dict]:
    """See ``_run_block``; runs it with ``EVAL_TORCH_THREADS`` torch threads."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(EVAL_TORCH_THREADS)
    try:
        return _run_block(spec, block, write, store_here)
    finally:
        torch.set_num_threads(before)


def _run_block(spec: RunSpec, block: list[Job], write: list[bool] | None = None, store_here: bool = True) -> list[dict]:
    """Run one block of episodes (same policy, checkpoint, condition and seed; ``spec.batch``
    consecutive episode indices) in this process; env, policy and perturbations are cached per
    worker. A policy that ``batches`` steps the block's episodes in lockstep with one batched
    policy call per round; any other runs them one by one. Only the episodes with ``write[i]``
    are stored (a resumed block re-runs whole, so its batch is the same as in an uninterrupted run)
    and reported. With ``store_here`` False the records are returned (under "record") for the
    caller to write: the Ray backend writes on the driver, so workers need no shared filesystem."""
    from robustbench_sf.protocol.conditions import get_condition
    from robustbench_sf.protocol.profiles import get_profile
    from robustbench_sf.rollout.episode import run_episode, run_episodes
    from robustbench_sf.rollout.seeding import EpisodeStreams
    from robustbench_sf.util.versions import software_versions

    write = [True] * len(block) if write is None else write
    job0 = block[0]
    policy = _policy_for(job0, spec.device)
    size = getattr(policy, "train_meta", {}).get("image_size") or get_profile(spec.profile).image_size
    ckey = ("condition", job0.condition)
    if ckey not in _CACHE:
        _CACHE[ckey] = get_condition(job0.condition, spec.conditions_file).build()
    perturbations = _CACHE[ckey]
    streams = [EpisodeStreams(j.seed, spec.task, j.condition, j.episode) for j in block]
    videos = [j.episode < spec.record and j.seed == spec.seeds[0] for j in block]
    if len(block) > 1 and kind_of(policy).batches:
        recs = run_episodes([_env(spec, size, i) for i in range(len(block))], policy, streams, perturbations,
                            record=videos)
        batch = len(block)
    else:
        recs = [run_episode(_env(spec, size, 0), policy, st, perturbations, record=v) for st, v in zip(streams, videos)]
        batch = 1
    store = spec.store
    outs = []
    for job, rec, video, keep in zip(block, recs, videos, write):
        frames = rec.pop("frames", None)
        if not keep:
            continue
        with_run_fields(rec, versions=software_versions(), batch=batch)
        out = {"policy": job.policy, "condition": job.condition, "success": rec["success"], "failure": rec["failure"]}
        if video and frames:
            from robustbench_sf.train.video import episode_video_path, video_bytes, write_video
            rel = episode_video_path(spec.task, job.condition, job.policy, job.seed, job.episode, rec["success"],
                                     spec.video_format)
            if store_here:
                write_video(spec.store.videos / rel, frames)
            else:
                out["video"] = (str(rel), video_bytes(rel.suffix, frames))
        if store_here:
            store.write(job.key(spec.task), rec)
        else:
            out.update(key=job.key(spec.task), record=rec)
        outs.append(out)
    return outs


def run_job(spec: RunSpec, job: Job, write: bool = True) -> dict:
    """One episode alone (batch 1) in this process; see ``run_block``."""
    return run_block(spec, [job], store_here=write)[0]
