"""The built-in non-learned policies (random floor, scripted expert). The interface ``Policy``
and the window it receives are defined in ``robustbench_sf.api`` (re-exported here)."""
from __future__ import annotations

import numpy as np

from robustbench_sf.api import ACTION_DIM, STATE_DIM, Policy  # noqa: F401  (the contract lives in the core)


class RandomPolicy(Policy):
    """Uniform random targets in a box around the current eef position (a floor for tables)."""

    name = "random"

    def act(self, window, rng):
        state = window["states"][-1]
        pos = state[:3] + rng.uniform(-0.05, 0.05, size=(self.horizon, 3))
        rot = np.repeat(state[None, 3:6], self.horizon, axis=0)
        grip = rng.choice([-1.0, 1.0], size=(self.horizon, 1))
        return np.concatenate([pos, rot, grip], axis=1).astype(np.float32)


class ExpertPolicy(Policy):
    """The task's scripted expert behind the policy interface (privileged: it reads the env).
    Returns one action per call (T_p = n_action_steps = 1): it re-plans every step."""

    name = "expert"
    privileged = True
    horizon = 1
    n_action_steps = 1

    def __init__(self):
        self.env = None
        self.expert = None

    def bind(self, env) -> None:
        """Give the expert its env (the runner does this for privileged policies only)."""
        self.env = env
        self.expert = env.task.make_expert()

    def reset(self):
        if self.expert is not None:
            self.expert.reset(self.env)

    def act(self, window, rng):
        return self.expert.act(self.env)[None]
