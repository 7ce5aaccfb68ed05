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


def gym_id(task_name: str) -> str:
    """``close_box`` -> ``sfbench/CloseBox-v0``."""
    return "sfbench/" + "".join(w.capitalize() for w in task_name.split("_")) + "-v0"


class SfbenchGymEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, task: str, image_size: int | None = None, render_mode: str | None = "rgb_array", **config):
        self.task = TASKS.get(task)(**config)
        self.env = self.task.make_env(image_size)
        size = image_size or self.task.config.image_size
        self.render_mode = render_mode
        self.observation_space = spaces.Dict({
            "image": spaces.Box(0, 255, (size, size, 3), np.uint8),
            "state": spaces.Box(-np.inf, np.inf, (STATE_DIM,), np.float32),
        })
        # x, y, z (m, world), rotation vector (rad, relative to the nominal frame), gripper command
        self.action_space = spaces.Box(np.array([-1, -1, 0, -np.pi, -np.pi, -np.pi, -1], np.float32),
                                       np.array([1, 1, 2, np.pi, np.pi, np.pi, 1], np.float32))
        assert self.action_space.shape == (ACTION_DIM,)
        self._last = None

    def _split(self, obs: dict):
        self._last = obs["image"]
        return {"image": obs["image"], "state": obs["state"]}, {k: obs[k] for k in PRIVILEGED_KEYS if k in obs}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, info = self._split(self.env.reset(self.np_random))
        return obs, {**info, "scene": self.env.scene_params}

    def step(self, action):
        obs, info = self._split(self.env.step(np.asarray(action, np.float32)))
        success = self.env.is_success()
        info["is_success"] = success
        return obs, float(success), success, False, info

    def render(self):
        return self._last

    def close(self):
        self.env.close()


def register_all() -> list[str]:
    """Register every task in the registry with Gymnasium; returns the ids."""
    ids = []
    for name, cls in TASKS.items():
        env_id = gym_id(name)
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point="robustbench_sf.tasks.gym_env:SfbenchGymEnv", kwargs={"task": name},
                         max_episode_steps=cls.config_cls().horizon)
        ids.append(env_id)
    return ids


register_all()
