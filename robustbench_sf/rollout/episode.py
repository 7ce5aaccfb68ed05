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

from robustbench_sf.api import (
    ACTION_DIM,  # noqa: E402
    Perturbation,
    kind_of,
    task_instruction,
)
from robustbench_sf.rollout.fingerprint import ActionDigest, scene_fingerprint
from robustbench_sf.rollout.seeding import EpisodeStreams
from robustbench_sf.store.record import episode_record


class PerturbedEpisode:
    """One episode's perturbation bookkeeping on ``env``; ``params`` collects everything drawn."""

    def __init__(self, env, streams: EpisodeStreams, perturbations: Sequence):
        self.env, self.streams = env, streams
        self.perturbations = list(perturbations)
        self.rngs = {p.name: streams.perturbation(p.name) for p in self.perturbations}
        self.sense_rngs = {p.name: streams.perturbation(f"{p.name}/observation") for p in self.perturbations
                           if type(p).on_observation is not Perturbation.on_observation}
        """Per-step observation noise draws from its own stream (the scene's draws never shift)."""
        self.delay = sum(int(p.delay_steps()) for p in self.perturbations)
        """Control steps held before each new chunk takes effect (the perturbations' ``delay_steps``)."""
        self.params: dict = {}

    def start(self, privileged: bool = False) -> dict:
        """Model hooks, reset, reset hooks. Returns the first observation."""
        for p in self.perturbations:
            self.params[p.name] = {"model": p.on_model(self.env, self.rngs[p.name])}
        self.env.reset(self.streams.scene())
        self.params["scene"] = self.env.scene_params
        for p in self.perturbations:
            self.params[p.name]["reset"] = p.on_reset(self.env, self.rngs[p.name])
        return self.sense(self.env.observe(privileged=privileged))

    def sense(self, obs: dict) -> dict:
        """``obs`` as the policy's sensors report it (each perturbation's ``on_observation``)."""
        if not self.sense_rngs:  # the common case, every step: nothing reports differently
            return obs
        for p in self.perturbations:
            if p.name in self.sense_rngs:
                obs = p.on_observation(obs, self.sense_rngs[p.name])
        return obs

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


class Rollout:
    """One episode as a stepper, so several can run in lockstep (``run_episodes``).

    The runner owns the observation window and the executed-action history (so a mid-rollout
    displacement leaves the history stale), executes the first n_action_steps of every chunk, caps
    the episode at the task's horizon, and never hands privileged fields to the policy. Faults
    (policy raises, returns the wrong shape or non-finite values, simulation goes unstable) end
    the episode as a failure with a reason. Use: ``start()``, then while ``advance()`` returns a
    window, ``give(chunk)``; ``record()`` is the episode's record."""

    def __init__(self, env, policy, streams: EpisodeStreams, perturbations: Sequence = (), record: bool = False,
                 stop_on_success: bool = True):
        self.env, self.policy, self.record_frames, self.stop_on_success = env, policy, record, stop_on_success
        self.instruction = task_instruction(env.task)
        self.episode = PerturbedEpisode(env, streams, perturbations)
        self.rng = streams.policy()
        self.t_start = time.perf_counter()
        self.done, self.success, self.failure, self.steps, self.infer = False, False, None, 0, []
        self.chunk, self.k, self.t, self.frames = None, 0, 0, None
        self.hold = 0
        """Steps still to hold the last action before the current chunk starts (an inference delay)."""
        self.actions, self.scene_fp = ActionDigest(), None

    def start(self) -> None:
        policy, env = self.policy, self.env
        if policy.privileged:
            policy.bind(env)
        try:
            obs = self.episode.start(privileged=False)
        except Exception as exc:  # e.g. a perturbation that cannot place its object: this episode's fault
            self.episode.end()
            self.done, self._fault = True, fault_record(f"scene setup failed: {type(exc).__name__}: {exc}",
                                                        self.episode.params, time.perf_counter() - self.t_start)
            return
        self._fault = None
        self.scene_fp = scene_fingerprint(env.sim_state(), self.episode.params)
        policy.reset()
        self.images = deque([obs["image"]] * policy.n_obs_steps, maxlen=policy.n_obs_steps)
        self.states = deque([obs["state"]] * policy.n_obs_steps, maxlen=policy.n_obs_steps)
        self.last_action = policy.pad_action(obs["state"])
        """What a held step repeats: the last executed action (before the first: the pad action)."""
        self.history = deque([self.last_action] * policy.history_steps, maxlen=policy.history_steps)
        self.frames = [self._view_frame(obs, False)] if self.record_frames else None

    def advance(self) -> dict | None:
        """Step the env until the policy must be asked for a new chunk (returns the window) or the
        episode ends (returns None; ``done`` is then True)."""
        env, policy = self.env, self.policy
        while not self.done:
            if self.t >= env.config.horizon:
                self._finish()
                break
            if not self._stepped_hooks:
                try:
                    changed = self.episode.before_step(self.t)
                except Exception as exc:
                    self._finish(f"perturbation failed at step {self.t}: {type(exc).__name__}: {exc}")
                    break
                self._stepped_hooks = True
                if changed:  # the scene changed: the latest frame must show it
                    obs = self.episode.sense(env.observe(privileged=False))
                    self.images[-1], self.states[-1] = obs["image"], obs["state"]
                    if self.frames is not None:  # and the video marks the step
                        self.frames[-1] = self._view_frame(obs, True)
            if self.hold > 0:
                self._step(hold=True)
                continue
            if self.chunk is None or self.k >= min(policy.n_action_steps, len(self.chunk)):
                return {"images": np.stack(self.images), "states": np.stack(self.states),
                        "history": np.stack(self.history), "instruction": self.instruction}
            self._step()
        return None

    _stepped_hooks = False

    def _view_frame(self, obs: dict, mark: bool) -> np.ndarray:
        """A video frame: the env's viewing-size render (``view``) when it has one, else the policy's image."""
        view = getattr(self.env, "view", None)
        return view(mark) if view is not None else obs["image"]

    def give(self, chunk, infer_ms: float = float("nan")) -> None:
        """The policy's answer to the last window: a (T_p, 7) chunk, or the exception it raised."""
        if isinstance(chunk, BaseException):
            self._finish(f"policy raised {type(chunk).__name__}: {chunk}")
            return
        self.infer.append(infer_ms)
        chunk = np.asarray(chunk, dtype=np.float32)
        failure = check_chunk(chunk)
        if failure:
            self._finish(failure)
            return
        self.chunk, self.k = chunk, 0
        self.hold = self.episode.delay
        self._step(hold=self.hold > 0)

    def _step(self, hold: bool = False) -> None:
        """One control step: the chunk's next action, or (``hold``) the last executed one again."""
        env = self.env
        if hold:
            action, self.hold = self.last_action, self.hold - 1
        else:
            action = self.chunk[self.k]
            self.k += 1
        self.last_action = action
        self.actions.update(action)
        obs = self.episode.sense(env.step(action, privileged=False))
        self.steps = self.t + 1
        self.t += 1
        self._stepped_hooks = False
        if env.is_unstable():
            self._finish("simulation unstable")
            return
        self.history.append(action)
        self.images.append(obs["image"])
        self.states.append(obs["state"])
        if self.frames is not None:
            self.frames.append(self._view_frame(obs, False))
        if env.is_success():
            self.success = True
            if self.stop_on_success:
                self._finish()

    def _finish(self, failure: str | None = None) -> None:
        self.failure, self.done = failure, True
        self.wall_s = time.perf_counter() - self.t_start
        self.episode.end()
        self.success_end = self.success if self.stop_on_success else self.env.is_success()

    def record(self) -> dict:
        if self._fault is not None:
            return self._fault
        infer = [x for x in self.infer if np.isfinite(x)]
        rec = episode_record(success=self.success, success_end=bool(self.success_end and not self.failure),
                             steps=self.steps, wall_s=self.wall_s,
                             infer_ms_mean=float(np.mean(infer)) if infer else float("nan"),
                             infer_ms_p90=float(np.percentile(infer, 90)) if infer else float("nan"),
                             failure=self.failure, params=self.episode.params,
                             scene_fingerprint=self.scene_fp, actions_digest=self.actions.hexdigest())
        if self.frames is not None:
            rec["frames"] = self.frames
        return rec


def run_episode(env, policy, streams: EpisodeStreams, perturbations: Sequence = (), record: bool = False,
                stop_on_success: bool = True) -> dict:
    """Roll ``policy`` out for one episode key; returns the episode's record (a JSON-able dict;
    see ``Rollout``). With ``record``, frames are returned under "frames"."""
    rollout = Rollout(env, policy, streams, perturbations, record, stop_on_success)
    rollout.start()
    while (window := rollout.advance()) is not None:
        t0 = time.perf_counter()
        try:
            chunk = policy.act(window, rollout.rng)
        except Exception as exc:  # a faulty policy fails its episode, not the run
            rollout.give(exc)
            continue
        rollout.give(chunk, 1000 * (time.perf_counter() - t0))
    return rollout.record()


def run_episodes(envs: Sequence, policy, streams: Sequence[EpisodeStreams], perturbations: Sequence = (),
                 record: Sequence[bool] | None = None, stop_on_success: bool = True) -> list[dict]:
    """Roll out len(streams) episodes in lockstep, one env each (``envs[i]`` for ``streams[i]``),
    asking the policy once per round for every episode that needs a new chunk
    (``policy.act_batch``). Each record's ``infer_ms_mean`` / ``infer_ms_p90`` are over the batched
    calls' times (what the episode waited). Records depend on the batch's composition only through the policy's batched
    arithmetic; the runner keeps batches fixed (episode blocks) so they are reproducible."""
    if len(streams) > 1 and not kind_of(policy).batches:
        raise ValueError(f"policy '{policy.name}' does not batch (its act may keep per-episode state); "
                         f"run its episodes one at a time")
    if len(envs) < len(streams):
        raise ValueError(f"{len(streams)} episodes need as many envs, got {len(envs)}")
    record = list(record) if record is not None else [False] * len(streams)
    rollouts = [Rollout(env, policy, s, perturbations, r, stop_on_success)
                for env, s, r in zip(envs, streams, record)]
    for r in rollouts:
        r.start()
    while True:
        asking = [(r, w) for r in rollouts if not r.done and (w := r.advance()) is not None]
        if not asking:
            break
        t0 = time.perf_counter()
        try:
            chunks = list(policy.act_batch([w for _, w in asking], [r.rng for r, _ in asking]))
            if len(chunks) != len(asking):
                raise ValueError(f"act_batch returned {len(chunks)} chunks for {len(asking)} windows")
        except Exception as exc:  # the whole call failed: every asking episode fails with it
            chunks = [exc] * len(asking)
        ms = 1000 * (time.perf_counter() - t0)
        for (r, _), chunk in zip(asking, chunks):
            r.give(chunk, ms)
    return [r.record() for r in rollouts]


def fault_record(reason: str, params: dict | None = None, wall_s: float = float("nan")) -> dict:
    """The record of an episode that ended before any control step (scene setup failed, or its
    worker crashed, hung or outgrew its memory ceiling): a failure with ``reason``."""
    nan = float("nan")
    return episode_record(success=False, success_end=False, steps=0, wall_s=wall_s, infer_ms_mean=nan,
                          infer_ms_p90=nan, failure=reason, params=params or {})


def check_chunk(chunk: np.ndarray) -> str | None:
    """Why ``chunk`` (T_p, 7) cannot be executed (one line), or None when it can."""
    if chunk.ndim != 2 or chunk.shape[1] != ACTION_DIM or chunk.shape[0] < 1:
        return f"bad action shape {tuple(chunk.shape)}, expected (T_p, {ACTION_DIM})"
    if not np.all(np.isfinite(chunk)):
        return "non-finite action"
    return None

