"""appearance: recolour the task's target object per episode (box and lid, cube; visual only)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robustbench_sf.perturbations.base import Perturbation
from robustbench_sf.registry import PERTURBATIONS


@PERTURBATIONS.register("appearance")
@dataclass(frozen=True)
class Appearance(Perturbation):
    """The target object's rendered colour moved toward a colour drawn uniformly from the RGB cube
    per episode: every visual geom of the object (``env.object_geoms(target)``: a box's walls,
    bottom, lid and knob; a cube) becomes ``orig + strength * (drawn - mean)``, clipped to [0, 1],
    where ``mean`` is the object's mean colour, so parts keep their contrast (a knob stays darker
    than its lid) while the object as a whole takes the drawn colour at ``strength`` 1. One dose,
    ``strength`` (0: the nominal colours, bit for bit). Alpha is kept; the built-in objects' geoms
    have no material or texture, so specularity and texture are not varied.
    Written into ``model.geom_rgba`` before the reset; collision geoms, the simulator state and the
    segmentation are untouched, so the expert is unaffected and a blind policy's records equal its
    level 0 records."""

    strength: float = 0.5
    """How far (0-1) the object's colour moves toward the drawn one (the dose)."""

    name = "appearance"
    changes = ("image",)
    dose, dose_max = "strength", 1.0
    limits = {"strength": (0.0, 1.0)}

    def on_model(self, env, rng):
        geoms = env.object_geoms(env.task.target_object)
        orig = self.saved(env)
        if not orig:  # the untouched colours, before this episode changes them
            orig["rgba"] = env.model.geom_rgba[geoms].copy()
        base = orig["rgba"]
        drawn = rng.uniform(0.0, 1.0, size=3)
        mean = base[:, :3].mean(axis=0)
        rgba = base.copy()
        if self.strength > 0:  # (at dose 0 the stored colours, bit for bit)
            rgba[:, :3] = np.clip(base[:, :3] + self.strength * (drawn - mean), 0.0, 1.0)
        env.model.geom_rgba[geoms] = rgba
        return {"colour": drawn.tolist()}

    def undo(self, env):
        orig = self.saved(env)
        if orig:
            env.model.geom_rgba[env.object_geoms(env.task.target_object)] = orig["rgba"]
