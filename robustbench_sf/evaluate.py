"""Sequential evaluation of one policy on one task and condition over seeded episodes.

(The parallel runner with the results store builds on this; every rollout goes through
``robustbench_sf.episode.run_episode``: there is one episode loop.)
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from robustbench_sf.checkpoint import file_hash, load_policy
from robustbench_sf.conditions import get_condition
from robustbench_sf.demos import make_task
from robustbench_sf.episode import run_episode
from robustbench_sf.errors import SfbenchError
from robustbench_sf.registry import POLICIES
from robustbench_sf.seeding import EpisodeStreams
from robustbench_sf.training import default_checkpoint


def checkpoint_path(name: str, task: str, profile: str, checkpoint: str | Path | None = None) -> Path | None:
    """The checkpoint a policy is evaluated from (None for policies that need none)."""
    cls = POLICIES.get(name)
    if not hasattr(cls, "build_model"):
        return None
    path = Path(checkpoint) if checkpoint else default_checkpoint(task, name, profile)
    if not path.exists():
        raise SfbenchError(f"no checkpoint for '{name}' on {task} ({path}); train it with: "
                           f"sfbench train --task {task} --policy {name} --profile {profile}")
    return path


def resolve_policy(name: str, task: str, profile: str, checkpoint: str | Path | None = None):
    """(policy, checkpoint id). Trainable policies load ``checkpoint`` or the profile's default one."""
    path = checkpoint_path(name, task, profile, checkpoint)
    if path is None:
        return POLICIES.get(name)(), "none"
    return load_policy(path, expect=name), file_hash(path)


def evaluate(task: str, policy_name: str, condition: str = "level0", episodes: int = 20,
             seeds: Sequence[int] = (42,), profile: str = "quick", checkpoint: str | None = None,
             image_size: int | None = None, progress: bool = True, conditions_file: str | None = None) -> dict:
    if episodes <= 0:
        raise SfbenchError(f"--episodes must be positive, got {episodes}")
    from robustbench_sf.profiles import get_profile

    prof = get_profile(profile)
    policy, ckpt = resolve_policy(policy_name, task, profile, checkpoint)
    size = image_size or getattr(policy, "train_meta", {}).get("image_size") or prof.image_size
    env = make_task(task, image_size=size).make_env()
    perturbations = get_condition(condition, conditions_file).build()
    records = []
    total = episodes * len(seeds)
    bar = None
    if progress:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
        bar = Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                       TextColumn("{task.fields[info]}"), TimeRemainingColumn())
        bar.start()
        job = bar.add_task(f"{policy_name} {task} {condition}", total=total, info="")
    try:
        for seed in seeds:
            for i in range(episodes):
                rec = run_episode(env, policy, EpisodeStreams(seed, task, condition, i), perturbations)
                rec.update(task=task, condition=condition, policy=policy_name, checkpoint=ckpt, seed=seed, episode=i)
                records.append(rec)
                if bar:
                    ok = sum(r["success"] for r in records)
                    bar.update(job, advance=1, info=f"success {ok}/{len(records)}")
    finally:
        if bar:
            bar.stop()
        env.close()
    per_seed = {s: float(np.mean([r["success"] for r in records if r["seed"] == s])) for s in seeds}
    return {"task": task, "condition": condition, "policy": policy_name, "episodes": len(records),
            "success": float(np.mean(list(per_seed.values()))), "per_seed": per_seed,
            "failures": sorted({r["failure"] for r in records if r["failure"]}),
            "infer_ms_mean": float(np.nanmean([r["infer_ms_mean"] for r in records])), "records": records}
