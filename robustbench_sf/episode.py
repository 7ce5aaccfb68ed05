"""Episode mechanics shared by every rollout: perturbation hooks around reset and each step.

Order within an episode:
    on_model (each perturbation) -> task reset (placement + jitter, scene stream) ->
    on_reset (each) -> control steps, each preceded by every on_step(t) -> undo (reverse order).
Each perturbation draws from its own stream (``EpisodeStreams.perturbation(name)``).
"""
from __future__ import annotations

import time
from collections import deque
from typing import Sequence

import numpy as np

from robustbench_sf.seeding import EpisodeStreams

from robustbench_sf.api import ACTION_DIM  # noqa: E402


class PerturbedEpisode:
    """One episode's perturbation bookkeeping on ``env``; ``params`` collects everything drawn."""

    def __init__(self, env, streams: EpisodeStreams, perturbations: Sequence):
        self.env, self.streams = env, streams
        self.perturbations = list(perturbations)
        self.rngs = {p.name: streams.perturbation(p.name) for p in self.perturbations}
        self.params: dict = {}

    def start(self, privileged: bool = False) -> dict:
        """Model hooks, reset, reset hooks. Returns the first observation."""
        for p in self.perturbations:
            self.params[p.name] = {"model": p.on_model(self.env, self.rngs[p.name])}
        self.env.reset(self.streams.scene())
        self.params["scene"] = self.env.scene_params
        for p in self.perturbations:
            self.params[p.name]["reset"] = p.on_reset(self.env, self.rngs[p.name])
        return self.env.observe(privileged=privileged)

    def before_step(self, t: int) -> bool:
        """Run every on_step(t) hook and record what it drew. True if any changed something."""
        changed = False
        for p in self.perturbations:
            drawn = p.on_step(self.env, t, self.rngs[p.name])
            if drawn:
                self.params[p.name].setdefault("steps", []).append(drawn)
                changed = True
        return changed

    def end(self) -> None:
        for p in reversed(self.perturbations):
            p.undo(self.env)


def run_episode(env, policy, streams: EpisodeStreams, perturbations: Sequence = (), record: bool = False,
                stop_on_success: bool = True) -> dict:
    """Roll ``policy`` out for one episode key; returns the episode's record (a JSON-able dict).

    The runner owns the observation window and the executed-action history (so a mid-rollout
    displacement leaves the history stale), executes the first n_action_steps of every chunk, caps
    the episode at the task's horizon, and never hands privileged fields to the policy. Faults
    (policy raises, returns the wrong shape or non-finite values, simulation goes unstable) end
    the episode as a failure with a reason. With ``record``, frames are returned under "frames".
    """
    if policy.privileged:
        policy.bind(env)
    episode = PerturbedEpisode(env, streams, perturbations)
    t_start = time.perf_counter()
    try:
        obs = episode.start(privileged=False)
    except Exception as exc:  # e.g. a perturbation that cannot place its object: this episode's fault
        episode.end()
        return fault_record(f"scene setup failed: {type(exc).__name__}: {exc}", episode.params,
                            time.perf_counter() - t_start)
    policy.reset()
    images = deque([obs["image"]] * policy.n_obs_steps, maxlen=policy.n_obs_steps)
    states = deque([obs["state"]] * policy.n_obs_steps, maxlen=policy.n_obs_steps)
    history = deque([policy.pad_action(obs["state"])] * policy.history_steps, maxlen=policy.history_steps)
    rng = streams.policy()
    frames = [obs["image"]] if record else None
    chunk, k, success, failure, infer = None, 0, False, None, []
    steps = 0
    for t in range(env.config.horizon):
        try:
            changed = episode.before_step(t)
        except Exception as exc:
            failure = f"perturbation failed at step {t}: {type(exc).__name__}: {exc}"
            break
        if changed:  # the scene changed: the latest frame must show it
            obs = env.observe(privileged=False)
            images[-1], states[-1] = obs["image"], obs["state"]
        if chunk is None or k >= min(policy.n_action_steps, len(chunk)):
            window = {"images": np.stack(images), "states": np.stack(states), "history": np.stack(history)}
            t0 = time.perf_counter()
            try:
                chunk = np.asarray(policy.act(window, rng), dtype=np.float32)
            except Exception as exc:  # a faulty policy fails its episode, not the run
                failure = f"policy raised {type(exc).__name__}: {exc}"
                break
            infer.append(1000 * (time.perf_counter() - t0))
            failure = _check_chunk(chunk)
            if failure:
                break
            k = 0
        action = chunk[k]
        k += 1
        obs = env.step(action, privileged=False)
        steps = t + 1
        if env.is_unstable():
            failure = "simulation unstable"
            break
        history.append(action)
        images.append(obs["image"])
        states.append(obs["state"])
        if record:
            frames.append(obs["image"])
        if env.is_success():
            success = True
            if stop_on_success:
                break
    episode.end()
    success_end = success if stop_on_success else env.is_success()
    rec = {"success": success, "success_end": bool(success_end and not failure), "steps": steps,
           "wall_s": time.perf_counter() - t_start,
           "infer_ms_mean": float(np.mean(infer)) if infer else float("nan"),
           "infer_ms_p90": float(np.percentile(infer, 90)) if infer else float("nan"),
           "failure": failure, "params": episode.params}
    if record:
        rec["frames"] = frames
    return rec


def fault_record(reason: str, params: dict | None = None, wall_s: float = float("nan")) -> dict:
    """The record of an episode that ended before any control step (scene setup failed, or its
    worker crashed, hung or outgrew its memory ceiling): a failure with ``reason``."""
    nan = float("nan")
    return {"success": False, "success_end": False, "steps": 0, "wall_s": wall_s, "infer_ms_mean": nan,
            "infer_ms_p90": nan, "failure": reason, "params": params or {}}


def _check_chunk(chunk: np.ndarray) -> str | None:
    if chunk.ndim != 2 or chunk.shape[1] != ACTION_DIM or chunk.shape[0] < 1:
        return f"bad action shape {tuple(chunk.shape)}, expected (T_p, {ACTION_DIM})"
    if not np.all(np.isfinite(chunk)):
        return "non-finite action"
    return None

