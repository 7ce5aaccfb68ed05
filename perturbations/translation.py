"""translation: move the target object in the table plane by a uniform offset (Pos Pert.)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perturbations.base import Perturbation
from robustbench_sf.registry import PERTURBATIONS


@PERTURBATIONS.register("translation")
@dataclass(frozen=True)
class Translation(Perturbation):
    """Offsets drawn uniformly from [-max_offset, max_offset] m per axis (x, y); placements outside
    the task's workspace or otherwise invalid for the task are redrawn (count recorded)."""

    max_offset: float = 0.15
    """Half-width (m) of the uniform offset per table axis."""
    max_redraws: int = 1000

    name = "translation"
    changes_physics = True

    def on_reset(self, env, rng):
        target = env.task.target_object
        pose = env.body_pose(target)
        for redraws in range(self.max_redraws + 1):
            offset = rng.uniform(-self.max_offset, self.max_offset, size=2)
            xy = pose[:2] + offset
            if env.task.placement_ok(env, xy):
                break
        else:
            raise RuntimeError(f"translation: no valid placement for {target} in {self.max_redraws} draws")
        env.set_object_pose(target, np.array([xy[0], xy[1], pose[2]]), pose[3:])
        return {"offset": offset.tolist(), "redraws": redraws}
