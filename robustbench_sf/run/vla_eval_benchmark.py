"""sfbench's tasks and conditions as a vla-eval benchmark: vla-eval's own orchestrator drives the
episodes (``vla-eval run``), the model server is whatever vla-eval serves, and sfbench supplies the
scenes, the perturbations and, with ``results``, records its paired statistics read.

A vla-eval config (YAML)::

    server: {url: "ws://HOST:PORT"}
    render: cpu
    benchmarks:
      - benchmark: "robustbench_sf.run.vla_eval_benchmark:SfbenchBenchmark"
        episodes_per_task: 10          # sfbench's episodes per seed
        params: {task: push_cube, conditions: [level0, camera_10cm], seeds: [42, 43, 44],
                 profile: quick, results: results/vla_eval, policy: my_vla}

One vla-eval task per (condition, seed), named ``CONDITION/seedSEED`` with ``suite`` the condition;
vla-eval's ``episode_idx`` is sfbench's episode index. Each episode is the scene sfbench's own
``run`` builds for that key (the same task stream, the same perturbation draws, the same scene
fingerprint), so a policy evaluated here and one evaluated by ``sfbench run`` meet on the same
scenes. Mid-rollout perturbations (a displacement) fire at the same control step as in ``run``.

The mapping, declared once here (the same as ``--policy vla-eval``'s client): an observation is
``{"images": {CAMERA: (H, W, 3) uint8}, "state": (7,) float32, "task_description": str}``, with
the task's camera (``config.camera``), H = W the profile's image size (px), the state sfbench's
(end-effector position m, rotation vector rad, gripper width m) and the task's instruction. An
action is ``{"actions": (7,) or (k, 7)}``: the absolute end-effector pose (m, rotation vector
rad) and gripper command of sfbench's tasks; of a chunk the first row runs (vla-eval asks again
every control step). Conditions that delay the policy (``inference_delay``) are refused: vla-eval's
live mode is where its server's real latency is measured.

With ``results``, every finished episode is written to that sfbench store as a record keyed by
``policy`` and ``checkpoint``, with the condition's definition id and the episode key, so
``sfbench table`` / ``compare`` pair it like any run. ``sfbench serve --wire vla-eval`` declares
both (and the image size) in its HELLO, which vla-eval's orchestrator passes in here; for another
server, name what it runs in the params. Each task names its sfbench key (``task``, ``condition``,
``seed``; vla-eval adds ``episode_idx``), so an sfbench server draws the episode's keyed noise and
its records equal an in-process run's; another server's noise is its own, and its records'
checkpoint id ends in ``:server-noise``. ``infer_ms`` is not measured here (NaN).
"""
from __future__ import annotations

import os
import time
from typing import Any, ClassVar, Sequence

import numpy as np
from vla_eval.benchmarks.base import StepBenchmark, StepResult

from robustbench_sf.api import task_instruction
from robustbench_sf.errors import SfbenchError
from robustbench_sf.protocol.conditions import definition_id, get_condition
from robustbench_sf.protocol.profiles import get_profile
from robustbench_sf.rollout.episode import PerturbedEpisode, check_chunk
from robustbench_sf.rollout.fingerprint import ActionDigest, scene_fingerprint
from robustbench_sf.rollout.seeding import EpisodeStreams
from robustbench_sf.run.vla_eval_server import action_spec, observation_spec
from robustbench_sf.store.record import episode_record, with_run_fields
from robustbench_sf.store.results import EpisodeKey, ResultsStore
from robustbench_sf.train.demos import make_task
from robustbench_sf.util.versions import software_versions


class SfbenchBenchmark(StepBenchmark):
    """See the module docstring. ``task`` and ``conditions`` default to the protocol's default task
    and condition; ``seeds`` are sfbench's rollout seeds; ``image_size`` (px) defaults to the
    profile's; ``conditions_file`` is a TOML of more conditions; ``noise`` "keyed" (declared by
    ``sfbench serve --wire vla-eval``) when the server draws the episode's keyed stream, else the
    records' checkpoint id ends in ``:server-noise``."""

    render_backends: ClassVar[frozenset[str]] = frozenset({"cpu", "gpu"})

    @classmethod
    def configure_render(cls, mode: str) -> dict[str, str]:
        """MuJoCo's EGL renderer on either backend (it runs headless on a CPU through Mesa)."""
        os.environ.setdefault("MUJOCO_GL", "egl")
        return {"MUJOCO_GL": os.environ["MUJOCO_GL"]}

    def __init__(self, task: str | None = None, conditions: Sequence[str] | None = None,
                 seeds: Sequence[int] = (42, 43, 44), profile: str = "quick", image_size: int | None = None,
                 conditions_file: str | None = None, results: str | None = None, policy: str | None = None,
                 checkpoint: str = "vla-eval-benchmark", noise: str = "server"):
        from robustbench_sf.protocol.definition import current

        super().__init__()
        task = task or current().default_task
        if not task:
            raise SfbenchError("the vla-eval benchmark needs a task: add `task: NAME` to its params")
        conditions = list(conditions or [current().default_condition])
        if results is not None and not policy:
            raise SfbenchError("the vla-eval benchmark writes records under a policy name: "
                               "add `policy: NAME` (what the server runs) to its params")
        self.task_name, self.seeds = task, [int(s) for s in seeds]
        self.size = int(image_size or get_profile(profile).image_size)
        self.spec = make_task(task, image_size=self.size)
        self.instruction = task_instruction(self.spec)
        self.conditions = {}
        for name in conditions:
            condition = get_condition(name, conditions_file)
            perturbations = condition.build()
            if any(int(p.delay_steps()) for p in perturbations):
                raise SfbenchError(f"condition '{name}' delays the policy; in vla-eval, run the server's own "
                                   "latency with `mode: live` instead")
            self.conditions[name] = (perturbations, definition_id(condition, task))
        self.store = ResultsStore(results) if results is not None else None
        self.policy = policy
        self.checkpoint = checkpoint if noise == "keyed" else f"{checkpoint}:server-noise"
        self.env = None
        self.episode: PerturbedEpisode | None = None

    # -- what vla-eval asks of a benchmark ------------------------------------------------------

    def get_tasks(self) -> list[dict]:
        return [{"name": f"{c}/seed{s}", "suite": c, "task": self.task_name, "condition": c, "seed": s}
                for c in self.conditions for s in self.seeds]

    def get_metadata(self) -> dict[str, Any]:
        return {"max_steps": int(self.spec.config.horizon), "task": self.task_name,
                "instruction": self.instruction, "image_size": self.size}

    def get_action_spec(self) -> dict:
        return action_spec()

    def get_observation_spec(self) -> dict:
        return observation_spec(self.spec.config.camera)

    def reset(self, task: dict) -> dict:
        if self.episode is not None:  # a previous episode vla-eval ended early: undo its perturbations
            self.episode.end()
        if self.env is None:
            self.env = self.spec.make_env()
        condition, seed, index = task["condition"], int(task["seed"]), int(task.get("episode_idx", 0))
        perturbations, self.definition = self.conditions[condition]
        streams = EpisodeStreams(seed, self.task_name, condition, index)
        self.key = EpisodeKey(self.task_name, condition, self.definition, self.policy or "", self.checkpoint,
                              seed, index)
        self.t0, self.t, self.success, self.failure = time.perf_counter(), 0, False, None
        self.actions = ActionDigest()
        self.episode = PerturbedEpisode(self.env, streams, perturbations)
        obs = self.episode.start(privileged=False)
        self.fingerprint = scene_fingerprint(self.env.sim_state(), self.episode.params)
        return self._hooks(obs)

    def step(self, action: dict) -> StepResult:
        chunk = np.asarray(action.get("actions") if isinstance(action, dict) else action, dtype=np.float32)
        failure = check_chunk(chunk if chunk.ndim == 2 else chunk[None])  # the runner's test, one row or a chunk
        if failure:
            return self._end(failure)
        row = chunk[0] if chunk.ndim == 2 else chunk
        self.actions.update(row)
        obs = self.episode.sense(self.env.step(row, privileged=False))
        self.t += 1
        if self.env.is_unstable():
            return self._end("simulation unstable")
        self.success = self.success or bool(self.env.is_success())
        if self.success or self.t >= self.spec.config.horizon:
            return self._end(None, obs)
        return StepResult(obs=self._hooks(obs), reward=0.0, done=False, info={})

    def make_obs(self, raw_obs: dict, task: dict) -> dict:
        return {"images": {self.spec.config.camera: raw_obs["image"]},
                "state": np.asarray(raw_obs["state"], dtype=np.float32),
                "task_description": self.instruction}

    def get_step_result(self, step_result: StepResult) -> dict:
        return {"success": bool(self.success), "steps": self.t, "failure": self.failure or "",
                "scene_fingerprint": self.fingerprint}

    def get_hold_action(self, last_action):
        """Live mode's stale tick: hold the last absolute target (the pose itself before the first)."""
        if last_action is not None:
            return last_action
        state = np.asarray(self.env.observe(privileged=False)["state"], dtype=np.float32)
        return {"actions": state}

    def cleanup(self) -> None:
        if self.episode is not None:
            self.episode.end()
            self.episode = None

    # -- sfbench's side ---------------------------------------------------------------------------

    def _hooks(self, obs: dict) -> dict:
        """Every perturbation's on_step hook for the coming step; the observation shows what changed."""
        if self.episode.before_step(self.t):
            obs = self.episode.sense(self.env.observe(privileged=False))
        return obs

    def _end(self, failure: str | None, obs: dict | None = None) -> StepResult:
        """The episode is over: undo the perturbations and, with a store, write its record."""
        self.failure, params = failure, self.episode.params
        self.episode.end()
        self.episode = None
        if self.store is not None:
            rec = episode_record(success=self.success, success_end=bool(self.success and not failure), steps=self.t,
                                 wall_s=time.perf_counter() - self.t0, infer_ms_mean=float("nan"),
                                 infer_ms_p90=float("nan"), failure=failure, params=params,
                                 scene_fingerprint=self.fingerprint, actions_digest=self.actions.hexdigest())
            self.store.write(self.key, with_run_fields(rec, versions=software_versions(), batch=1))
        return StepResult(obs=obs, reward=float(self.success), done=True, info={})
