"""Gymnasium wrappers: ``gymnasium.make("sfbench/CloseBox-v0")`` after ``import robustbench_sf.tasks.gym_env``.

Observation: Dict(image uint8 (H, W, 3), state float32 (7,)); privileged fields go to ``info``.
Action: Box(7,) absolute eef pose target + gripper (see ``robustbench_sf.tasks.env``). Reward: 1.0 on success
(the episode then terminates), else 0.0; truncation at the task's horizon.

Example:
    >>> import gymnasium, robustbench_sf.tasks.gym_env
    >>> env = gymnasium.make("sfbench/PickCube-v0")
    >>> obs, info = env.reset(seed=0)
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from robustbench_sf.registry import TASKS
from robustbench_sf.tasks.env import ACTION_DIM, PRIVILEGED_KEYS, STATE_DIM
from robustbench_sf.tasks.scene import TABLE_TOP_Z


def gym_id(task_name: str) -> str:
    """``close_box`` -> ``sfbench/CloseBox-v0``."""
    return "sfbench/" + "".join(w.capitalize() for w in task_name.split("_")) + "-v0"


EEF_LOW = np.array([-0.30, -0.30, TABLE_TOP_Z, -np.pi, -np.pi, -np.pi, -1.0], np.float32)
EEF_HIGH = np.array([0.30, 0.30, TABLE_TOP_Z + 0.5, np.pi, np.pi, np.pi, 1.0], np.float32)
"""The action Box: eef x, y within +-0.30 m of the table centre (the Panda's reach over the table;
every task's workspace is inside +-0.17 m), z from the table top to 0.5 m above it (m, world),
rotation vector +-pi rad, gripper -1 (open) .. +1 (closed)."""


class SfbenchGymEnv(gym.Env):
    """One sfbench task under one benchmark condition.

    ``condition`` (default ``level0``; ``conditions_file`` adds TOML ones) is applied exactly as the
    runner applies it: ``reset(seed=s, options={"episode": i})`` draws the scene and every
    perturbation from the episode key (s, task, condition, i), so it is the runner's episode i of
    seed s (``reset()`` without a seed goes on to the next index). ``info["params"]`` holds what
    was drawn. Actions outside ``EEF_LOW``/``EEF_HIGH`` are clipped; ``info["action_clipped"]`` says
    so per step and ``info["clipped_steps"]`` counts them over the episode."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, task: str, image_size: int | None = None, render_mode: str | None = "rgb_array",
                 condition: str = "level0", conditions_file: str | None = None, **config):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode={render_mode!r} is not supported: sfbench renders off-screen "
                             f"(headless EGL); use render_mode='rgb_array' and show the frames yourself")
        from robustbench_sf.protocol.conditions import get_condition

        self.task = TASKS.get(task)(**config)
        self.condition = condition
        self.perturbations = get_condition(condition, conditions_file).build()
        self.env = self.task.make_env(image_size)
        size = image_size or self.task.config.image_size
        self.render_mode = render_mode
        self.observation_space = spaces.Dict({
            "image": spaces.Box(0, 255, (size, size, 3), np.uint8),
            "state": spaces.Box(-np.inf, np.inf, (STATE_DIM,), np.float32),
        })
        self.action_space = spaces.Box(EEF_LOW, EEF_HIGH)
        assert self.action_space.shape == (ACTION_DIM,)
        self._last = None
        self._episode = None
        self._key = (0, -1)  # (seed, episode index) of the current episode
        self._clipped = 0

    def _split(self, obs: dict):
        self._last = obs["image"]
        return {"image": obs["image"], "state": obs["state"]}, {k: obs[k] for k in PRIVILEGED_KEYS if k in obs}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        from robustbench_sf.rollout.episode import PerturbedEpisode
        from robustbench_sf.rollout.seeding import EpisodeStreams

        super().reset(seed=seed)
        if self._episode is not None:
            self._episode.end()
        index = (options or {}).get("episode")
        if seed is not None:
            self._key = (seed, 0 if index is None else int(index))
        else:
            self._key = (self._key[0], self._key[1] + 1 if index is None else int(index))
        streams = EpisodeStreams(self._key[0], self.task.name, self.condition, self._key[1])
        self._episode = PerturbedEpisode(self.env, streams, self.perturbations)
        first = self._episode.start(privileged=True)  # as the runner: the sensors' reading (``sense``)
        if self._episode.before_step(0):  # a step-0 change is visible in the first observation
            first = self._episode.sense(self.env.observe(privileged=True))
        self._clipped = 0
        obs, info = self._split(first)
        return obs, {**info, "scene": self.env.scene_params, "params": self._episode.params,
                     "seed": self._key[0], "episode": self._key[1]}

    def step(self, action):
        if self._episode is None:
            raise RuntimeError("call reset() before step()")
        action = np.asarray(action, np.float32)
        clipped = np.clip(action, EEF_LOW, EEF_HIGH)
        was_clipped = bool(np.any(clipped != action))
        self._clipped += was_clipped
        self.env.apply(clipped)
        seen = self._episode.sense(self.env.observe(privileged=True))
        if self._episode.before_step(self.env.t):  # the runner's hooks for the next control step
            seen = self._episode.sense(self.env.observe(privileged=True))
        obs, info = self._split(seen)
        success = self.env.is_success()
        info.update(is_success=success, action_clipped=was_clipped, clipped_steps=self._clipped)
        return obs, float(success), success, False, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None; make the env with render_mode='rgb_array'")
            return None
        return self._last

    def close(self):
        if self._episode is not None:
            self._episode.end()
            self._episode = None
        self.env.close()


def create(**kwargs) -> SfbenchGymEnv:
    """Gymnasium's entry point. A plain function (no ``metadata``), so ``gymnasium.make(...,
    render_mode="human")`` reaches ``SfbenchGymEnv``, which refuses it in one line, instead of
    wrapping the env in a pygame window that cannot open on a headless machine."""
    return SfbenchGymEnv(**kwargs)


def register_all() -> list[str]:
    """Register every task in the registry with Gymnasium; returns the ids."""
    ids = []
    for name, cls in TASKS.items():
        env_id = gym_id(name)
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point="robustbench_sf.tasks.gym_env:create", kwargs={"task": name},
                         max_episode_steps=cls.config_cls().horizon)
        ids.append(env_id)
    return ids


register_all()
