"""The perturbation contract: a small class with no-op hooks, each handed an explicit Generator.

Hooks return the parameters they drew (JSON-able dict) so they are recorded with the episode:
    on_model(env, rng)    before the episode, on the model (textures, lights)
    on_reset(env, rng)    after the task placed its objects (joints, object placement)
    on_step(env, t, rng)  before control step ``t`` (mid-rollout changes)
    undo(env)             restore what ``on_model`` changed, without rebuilding the env
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, ClassVar

import numpy as np


@dataclass(frozen=True)
class Perturbation:
    """Base class; subclasses are frozen dataclasses whose fields are the perturbation's parameters."""

    name: ClassVar[str] = "none"
    changes_physics: ClassVar[bool] = False
    """True if the perturbation touches the simulator state (not only how it looks)."""
    acts_mid_rollout: ClassVar[bool] = False
    """True if ``on_step`` changes something during the rollout."""

    def params(self) -> dict[str, Any]:
        return asdict(self)

    def on_model(self, env, rng: np.random.Generator) -> dict:
        return {}

    def on_reset(self, env, rng: np.random.Generator) -> dict:
        return {}

    def on_step(self, env, t: int, rng: np.random.Generator) -> dict:
        return {}

    def undo(self, env) -> None:
        return None
