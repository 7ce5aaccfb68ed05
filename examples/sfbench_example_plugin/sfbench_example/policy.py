"""Wrapping a policy that already exists, with its own API and checkpoint format.

``LegacyReacher`` stands for someone's existing controller: it has ``predict(image, state)`` and
loads its own JSON "checkpoint". ``ReacherAdapter`` is the thin sfbench adapter around it.
"""
from __future__ import annotations

import json

import numpy as np

from robustbench_sf.api import Policy


class LegacyReacher:
    """A foreign policy: moves the gripper down by ``step`` metres per call, gripper closed."""

    def __init__(self, step: float = 0.01):
        self.step = step

    def predict(self, image: np.ndarray, state: np.ndarray) -> np.ndarray:
        return np.concatenate([state[:3] - [0.0, 0.0, self.step], state[3:6], [1.0]])


class ReacherAdapter(Policy):
    """sfbench adapter: one observation frame, re-plans every step, returns a (1, 7) chunk."""

    name = "example_reacher"
    n_obs_steps = 1
    horizon = 1
    n_action_steps = 1

    def __init__(self, inner: LegacyReacher | None = None):
        self.inner = inner or LegacyReacher()

    @classmethod
    def from_checkpoint(cls, path: str) -> "ReacherAdapter":
        """The foreign checkpoint format: JSON ``{"step": metres}``."""
        with open(path) as f:
            return cls(LegacyReacher(**json.load(f)))

    def act(self, window, rng):
        action = self.inner.predict(window["images"][-1], window["states"][-1])
        return np.asarray(action, dtype=np.float32)[None]
