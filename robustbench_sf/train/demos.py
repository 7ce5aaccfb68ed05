"""Scripted-expert rollouts: demonstration datasets and expert success rates.

The expert is privileged (reads simulator state); only its successful episodes become demos.
"""
from __future__ import annotations

import time
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from robustbench_sf.errors import SfbenchError
from robustbench_sf.protocol.conditions import get_condition
from robustbench_sf.protocol.definition import default_condition
from robustbench_sf.registry import PERTURBATIONS, TASKS
from robustbench_sf.rollout.episode import PerturbedEpisode
from robustbench_sf.rollout.seeding import EpisodeStreams
from robustbench_sf.train.data import Episode, check_dataset_target, write_dataset
from robustbench_sf.util.processes import worker_context, worker_started
from robustbench_sf.util.progress import progress_bar
from robustbench_sf.util.provenance import blas_core, cpu_model, gl_renderer
from robustbench_sf.util.versions import software_versions

DEMO_TAIL_STEPS = 5
"""Steps recorded after success so the demos show the robot settling, not stopping mid-motion."""


@dataclass
class ExpertOutcome:
    success: bool
    steps: int
    params: dict = field(default_factory=dict)
    episode: Episode | None = None


def make_task(name: str, **overrides):
    """The registered task ``name`` built with config ``overrides`` (a bad config: one line)."""
    cls = TASKS.get(name)
    try:
        return cls(**overrides)
    except (TypeError, ValueError) as exc:
        raise SfbenchError(f"task '{name}': {exc}") from None


def make_perturbations(names: Sequence[str]) -> list:
    return [PERTURBATIONS.get(n, allow_import=True)() for n in names]


def expert_episode(env, streams: EpisodeStreams, perturbations: Sequence = (), record: bool = False,
                   tail: int = DEMO_TAIL_STEPS) -> ExpertOutcome:
    """One expert rollout of episode ``streams``; records images/masks/states/actions if ``record``."""
    episode = PerturbedEpisode(env, streams, perturbations)
    env.track_render_state = record
    obs = episode.start(privileged=record)
    expert = env.task.make_expert()
    expert.reset(env)
    frames: dict[str, list] = {"images": [], "states": [], "actions": [], "masks": [], "object_poses": [],
                               "sim_states": []}
    success_at = None
    horizon = env.config.horizon
    for t in range(horizon):
        if episode.before_step(t) and record:
            obs = env.observe(privileged=True)
        action = expert.act(env)
        if record:
            frames["images"].append(obs["image"])
            frames["states"].append(obs["state"])
            frames["actions"].append(action)
            frames["masks"].append(obs["target_mask"])
            frames["object_poses"].append(obs["object_poses"].ravel())
            frames["sim_states"].append(env.render_state())  # the state the observation was rendered from
            obs = env.step(action, privileged=True)
        else:
            env.apply(action)  # the expert reads simulator state: no need to render
        if success_at is None and env.is_success():
            success_at = t + 1
        if success_at is not None and (not record or t + 1 >= success_at + tail):
            break
    episode.end()
    env.track_render_state = False
    recorded = Episode(**{k: np.stack(v) for k, v in frames.items()}) if record else None
    return ExpertOutcome(success_at is not None, success_at or horizon, episode.params, recorded)


_WORKER_ENV: tuple | None = None
"""(task name, env) of a demo worker process, built once by ``_demo_worker``."""


def _demo_perturbations(condition: tuple[str, str | None] | None) -> list:
    """The perturbations demos are recorded under: none, or a condition's (name, conditions file)."""
    return get_condition(*condition).build() if condition else []


def _demo_worker(task_name: str, overrides: dict, condition=None, env: dict | None = None,
                 parent_pid: int | None = None) -> None:
    global _WORKER_ENV
    if env is not None:
        worker_started(env, parent_pid)
    _WORKER_ENV = (task_name, make_task(task_name, **overrides).make_env(), _demo_perturbations(condition))


def _demo_attempt(seed: int, attempt: int) -> ExpertOutcome:
    task_name, env, perturbations = _WORKER_ENV
    return _record_attempt(env, task_name, seed, attempt, perturbations)


def _record_attempt(env, task_name: str, seed: int, attempt: int, perturbations=()) -> ExpertOutcome:
    outcome = expert_episode(env, EpisodeStreams(seed, task_name, "", attempt, "demos"), perturbations, record=True)
    outcome.episode.seed = attempt
    return outcome


def _attempts(task_name: str, overrides: dict, seed: int, limit: int, workers: int, condition=None):
    """Expert outcomes of attempts 0, 1, ... (at most ``limit``), in attempt order. With
    ``workers`` > 1 they run in that many worker processes, a few attempts ahead of the consumer;
    each attempt is a function of its key alone, so the outcomes are the same either way."""
    if workers <= 1:
        env = make_task(task_name, **overrides).make_env()
        perturbations = _demo_perturbations(condition)
        try:
            for attempt in range(limit):
                yield _record_attempt(env, task_name, seed, attempt, perturbations)
        finally:
            env.close()
        return
    import os
    from collections import deque
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(workers, mp_context=worker_context([__name__]), initializer=_demo_worker,
                             initargs=(task_name, overrides, condition, dict(os.environ), os.getpid())) as pool:
        ahead = deque()
        try:
            for attempt in range(limit):
                ahead.append(pool.submit(_demo_attempt, seed, attempt))
                if len(ahead) > 2 * workers:
                    yield ahead.popleft().result()
            while ahead:
                yield ahead.popleft().result()
        finally:
            for fut in ahead:
                fut.cancel()


def generate_demos(task_name: str, n: int, out: str | Path, seed: int = 0, image_size: int | None = None,
                   max_attempts: int | None = None, progress: bool = True, train_jitter: float | None = None,
                   workers: int = 1, condition: str | None = None, conditions_file: str | None = None) -> dict:
    """Run the expert until ``n`` successful episodes are recorded; write them to ``out``.

    Episode i's scene comes from ``EpisodeStreams(seed, task, "", i, purpose="demos")``. By default
    demos are never perturbed; ``condition`` records them under that condition's perturbations (a
    declared protocol variant, e.g. demos whose arm starts where init_joints puts it: the dataset's
    ``meta.json`` names the condition and its definition id). ``workers`` > 1 records attempts in
    that many processes; the dataset is the same (its content hash too).
    """
    if n <= 0:
        raise SfbenchError(f"--n must be positive, got {n}")
    from robustbench_sf.util import inputs

    inputs.seed(seed)
    inputs.image_size(image_size)
    inputs.distance(train_jitter, "--train-jitter")
    overrides = {"image_size": image_size} if image_size else {}
    if train_jitter is not None:
        overrides["train_jitter"] = train_jitter  # wider placement spread than the task's default
    inputs.positive_int(workers, "--workers")
    check_dataset_target(out)  # before any episode: never over a directory sfbench did not write
    task = make_task(task_name, **overrides)
    recorded_under = None
    if condition is not None:
        from robustbench_sf.protocol.conditions import definition_id

        recorded_under = {"name": condition, "definition": definition_id(get_condition(condition, conditions_file),
                                                                         task_name)}
    max_attempts = max_attempts or 2 * n + 10
    kept, discarded = [], 0
    t0 = time.perf_counter()
    bar = progress_bar(progress)
    outcomes = _attempts(task_name, overrides, seed, max_attempts, workers,
                         (condition, conditions_file) if condition is not None else None)
    with bar or nullcontext():
        job = bar.add_task(f"demos {task_name}", total=n, info="") if bar else None
        try:
            for outcome in outcomes:
                if outcome.success:
                    kept.append(outcome.episode)
                else:
                    discarded += 1
                if bar:
                    bar.update(job, completed=len(kept), info=f"discarded {discarded}")
                if len(kept) == n:
                    break
        finally:
            outcomes.close()
    if len(kept) < n:
        raise SfbenchError(f"expert solved only {len(kept)} of {max_attempts} {task_name} episodes")
    elapsed = time.perf_counter() - t0
    meta = {"task": task_name, "task_config": task.config.__dict__, "image_size": task.config.image_size,
            "state_dim": kept[0].states.shape[1], "action_dim": kept[0].actions.shape[1], "seed": seed,
            "n_kept": len(kept), "n_discarded": discarded,
            "seconds": round(elapsed, 2), "versions": software_versions(),
            "recorded_on": {"cpu": cpu_model(), "blas": blas_core(), "renderer": gl_renderer()}}
    if recorded_under is not None:
        meta["condition"] = recorded_under
    path = write_dataset(out, kept, meta)
    size = sum(f.stat().st_size for f in Path(path).iterdir())
    return {"path": str(path), "kept": len(kept), "discarded": discarded, "steps": sum(map(len, kept)),
            "seconds": elapsed, "bytes": size}


def expert_success(task_name: str, episodes: int, condition: str | None = None, extra: Sequence[str] = (),
                   seed: int = 42, conditions_file: str | None = None, progress: bool = True) -> dict:
    """Success rate of the scripted expert over ``episodes`` seeded episodes under ``condition``
    (plus the ``extra`` perturbation names). Episode i's scene comes from (seed, task, label, i)."""
    from robustbench_sf.util import inputs

    if episodes <= 0:
        raise SfbenchError(f"--episodes must be positive, got {episodes}")
    inputs.seed(seed)
    condition = condition or default_condition()
    perturbations = get_condition(condition, conditions_file).build() + make_perturbations(extra)
    label = "+".join([condition, *extra])
    env = make_task(task_name).make_env()
    successes, steps = 0, []
    bar = progress_bar(progress)
    with bar or nullcontext():
        job = bar.add_task(f"expert {task_name} {label}", total=episodes, info="") if bar else None
        for i in range(episodes):
            out = expert_episode(env, EpisodeStreams(seed, task_name, label, i), perturbations)
            successes += out.success
            steps.append(out.steps)
            if bar:
                bar.update(job, advance=1, info=f"success {successes}/{i + 1}")
    env.close()
    return {"task": task_name, "condition": label, "episodes": episodes, "successes": successes,
            "rate": successes / episodes, "mean_steps": float(np.mean(steps))}
