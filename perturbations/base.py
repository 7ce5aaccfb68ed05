"""The perturbation contract: a small class with no-op hooks, each handed an explicit Generator.

Hooks return the parameters they drew (JSON-able dict) so they are recorded with the episode:
    on_model(env, rng)    before the episode, on the model (textures, lights)
    on_reset(env, rng)    after the task placed its objects (joints, object placement)
    on_step(env, t, rng)  before control step ``t`` (mid-rollout changes)
    undo(env)             restore what ``on_model`` changed, without rebuilding the env
"""
from __future__ import annotations

import math
import weakref
from dataclasses import asdict, dataclass, fields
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
    limits: ClassVar[dict[str, tuple[float, float]]] = {}
    """Parameter -> (low, high), inclusive: checked when the perturbation is built, so a bad
    condition fails in one line before any episode runs."""

    def __post_init__(self) -> None:
        if type(self) is not Perturbation and self.name in ("", "none"):
            raise ValueError(f"{type(self).__name__} has no name: set the class attribute `name` (records and "
                             f"random streams are keyed by it)")
        self.validate()

    def validate(self) -> None:
        """Raise ValueError (one line) for a parameter of the wrong type, non-finite or outside
        ``limits``. Numeric fields (those with a numeric default) must be real numbers; None is
        accepted where the default is None. Subclasses add cross-field checks."""
        for f in fields(self):
            value, default = getattr(self, f.name), f.default
            if value is None and default is None:
                continue
            numeric = isinstance(default, (int, float)) and not isinstance(default, bool) or f.name in self.limits
            if not numeric:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"{self.name}: {f.name} must be a number, got {value!r}")
            if isinstance(default, int) and not isinstance(default, bool) and not isinstance(value, int):
                raise ValueError(f"{self.name}: {f.name} must be an integer, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"{self.name}: {f.name} must be finite, got {value!r}")
            lo, hi = self.limits.get(f.name, (-math.inf, math.inf))
            if not lo <= value <= hi:
                raise ValueError(f"{self.name}: {f.name}={value!r} is outside [{lo}, {hi}]")

    def params(self) -> dict[str, Any]:
        return asdict(self)

    def saved(self, env) -> dict:
        """This perturbation's own note of what it changed on ``env``, for ``undo`` (kept on the
        perturbation, per env, never on the env). Fill it in ``on_model`` only where a key is
        absent (so a repeated on_model keeps the untouched originals); ``forget(env)`` after undo."""
        notes = self.__dict__.get("_saved")
        if notes is None:
            notes = weakref.WeakKeyDictionary()
            object.__setattr__(self, "_saved", notes)  # frozen dataclass; not a parameter
        return notes.setdefault(env, {})

    def forget(self, env) -> None:
        self.__dict__.get("_saved", {}).pop(env, None)

    def on_model(self, env, rng: np.random.Generator) -> dict:
        return {}

    def on_reset(self, env, rng: np.random.Generator) -> dict:
        return {}

    def on_step(self, env, t: int, rng: np.random.Generator) -> dict:
        return {}

    def undo(self, env) -> None:
        return None
