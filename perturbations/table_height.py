"""table_height: the table top raised or lowered per episode with everything on it, the robot where it is."""
from __future__ import annotations

from dataclasses import dataclass

from robustbench_sf.perturbations.base import Perturbation
from robustbench_sf.registry import PERTURBATIONS


@PERTURBATIONS.register("table_height")
@dataclass(frozen=True)
class TableHeight(Perturbation):
    """The table (its top, legs and the task's markers, e.g. push_cube's target square) stands
    ``dz`` ~ U[-max_shift, max_shift] m above its built height, drawn per episode; the task then
    places its objects on the moved top (``env.rest_height``), so the objects start ``dz`` higher
    or lower against the robot base, the arm's home pose and the fixed camera: the arm must reach
    further down or stop higher, and the table's scale and position in the image change. One dose,
    ``max_shift`` (m; 0 is the built table, bit for bit). Written into ``model.body_pos`` before the
    reset (``env.shift_table``), always from the built height; undo puts the table back."""

    max_shift: float = 0.04
    """Half-width (m) of the uniform table-height offset (the dose)."""

    name = "table_height"
    changes_physics = True
    changes = ("target", "others", "image")
    dose, dose_max = "max_shift", 0.08
    limits = {"max_shift": (0.0, 0.15)}

    def on_model(self, env, rng):
        dz = float(rng.uniform(-self.max_shift, self.max_shift))
        env.shift_table(dz if self.max_shift > 0 else 0.0)
        return {"dz": dz}

    def undo(self, env):
        env.shift_table(0.0)
