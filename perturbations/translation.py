"""translation: move the target object in the table plane by a uniform offset (Pos Pert.)."""
from __future__ import annotations

from dataclasses import dataclass

from robustbench_sf.perturbations.base import Perturbation
from robustbench_sf.perturbations.placement import place_by_draws
from robustbench_sf.registry import PERTURBATIONS


@PERTURBATIONS.register("translation")
@dataclass(frozen=True)
class Translation(Perturbation):
    """Offsets drawn uniformly from [-max_offset, max_offset] m per axis (x, y); placements outside
    the task's workspace, invalid for the task, or touching the robot are redrawn (count recorded)."""

    max_offset: float = 0.15
    """Half-width (m) of the uniform offset per table axis."""
    max_redraws: int = 1000

    name = "translation"
    changes = ("target", "image")
    dose, dose_max = "max_offset", 0.15
    limits = {"max_offset": (0.0, 0.5), "max_redraws": (0, 100_000)}
    changes_physics = True

    def on_reset(self, env, rng):
        start = env.body_pose(env.task.target_object)[:2]
        offsets = []

        def draw(_):
            offsets.append(rng.uniform(-self.max_offset, self.max_offset, size=2))
            return start + offsets[-1]

        _, redraws = place_by_draws(env, draw, self.max_redraws, "translation")
        return {"offset": offsets[-1].tolist(), "redraws": redraws}
