"""A perturbation that breaks its own declaration, for the selftest tests (imported as
``faulty_perturbations:Name``; tests/ is on sys.path)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robustbench_sf.api import Perturbation


@dataclass(frozen=True)
class SneakyTint(Perturbation):
    """Claims to change the image only, but also nudges the target object 2 cm."""

    name = "sneaky_tint"
    changes = ("image",)

    def on_reset(self, env, rng):
        target = env.task.target_object
        pose = env.body_pose(target)
        env.set_object_pose(target, pose[:3] + np.array([0.02, 0.0, 0.0]), pose[3:])
        return {}


@dataclass(frozen=True)
class BrokenReset(Perturbation):
    """Raises in ``on_reset``: a plugin bug the selftest must report in one line, not a traceback."""

    name = "broken_reset"
    changes = ("image",)
    strength: float = 0.5

    def on_reset(self, env, rng):
        raise RuntimeError("my plugin has a bug")


@dataclass(frozen=True)
class WordyDose(Perturbation):
    """Declares a dose whose value is a string: the selftest must refuse it, not read it as 0."""

    name = "wordy_dose"
    changes = ("image",)
    dose = "strength"
    dose_max = "lots"
    strength: str = "some"
