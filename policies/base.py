"""The policy adapter interface.

A policy sees only what the runner hands it, one ``window`` per re-plan:
    images   uint8   (n_obs_steps, H, W, 3)   the last n_obs_steps camera frames, oldest first
    states   float32 (n_obs_steps, 7)         proprioception for the same steps (see robustbench_sf.tasks.env)
    history  float32 (T_h, 7)                 the last T_h executed actions, oldest first (the
                                              runner owns this buffer; padded with "hold" actions)
and returns a chunk (T_p, 7) of absolute eef pose + gripper actions; the runner executes the
first n_action_steps of it, then re-plans. Privileged fields never reach a policy.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np

ACTION_DIM = 7
STATE_DIM = 7


class Policy(ABC):
    """Base class of every policy adapter (learned, scripted or foreign)."""

    name: ClassVar[str] = "policy"
    n_obs_steps: int = 1
    history_steps: int = 8  #: T_h
    horizon: int = 8  #: T_p
    n_action_steps: int = 8
    inference_steps: int = 0  #: network evaluations per act() (0 = not a generative model)
    privileged: ClassVar[bool] = False
    """True for scripted checks that read the simulator (the runner then hands them the env)."""

    @classmethod
    def summary(cls) -> dict:
        """What ``sfbench list`` shows, without building any network."""
        kind = "privileged check" if cls.privileged else "baseline"
        return {"steps": cls.inference_steps, "T_h": cls.history_steps, "T_p": cls.horizon,
                "n_action_steps": cls.n_action_steps, "kind": kind}

    def reset(self) -> None:
        """Called at the start of every episode, after the scene is reset and perturbed."""

    def pad_action(self, state: np.ndarray) -> np.ndarray:
        """(7,) action that fills the executed-action history at episode start, from the first
        ``state`` (7,). Default: hold the measured pose, gripper open. Trained policies pad with
        their training actions' mid-range (what their demos were padded with)."""
        from robustbench_sf.data import hold_action
        return hold_action(state)

    @abstractmethod
    def act(self, window: dict, rng: np.random.Generator) -> np.ndarray:
        """(T_p, 7) float32 action chunk for ``window`` (see module docstring); noise from ``rng``."""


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
