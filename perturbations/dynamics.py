"""dynamics: the target's friction and mass and the arm's joint damping scaled per episode."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robustbench_sf.perturbations.base import Perturbation
from robustbench_sf.registry import PERTURBATIONS


def _subtree(model, root: int) -> np.ndarray:
    """Ids of body ``root`` and every body below it."""
    inside = np.zeros(model.nbody, bool)
    inside[root] = True
    for b in range(root + 1, model.nbody):  # MuJoCo numbers a child after its parent
        inside[b] = inside[model.body_parentid[b]]
    return np.flatnonzero(inside)


@PERTURBATIONS.register("dynamics")
@dataclass(frozen=True)
class Dynamics(Perturbation):
    """Three factors drawn log-uniformly from [1 / (1 + spread), 1 + spread] per episode: the
    target object's sliding friction (every geom of its bodies), its mass and inertia (every body
    of it, scaled alike), and the damping of the arm's joints. Always scaled from the model's
    stored values (never compounding across episodes); the arm's starting pose and the objects'
    placement are untouched, how they move under the same actions is not. ``spread`` 0 is the
    nominal model (every factor exactly 1)."""

    spread: float = 0.5
    """Largest relative change: factors within [1 / (1 + spread), 1 + spread] (the dose)."""

    name = "dynamics"
    changes_physics = True
    changes = ("arm", "target", "others", "image")
    dose, dose_max = "spread", 1.0
    limits = {"spread": (0.0, 9.0)}

    def _ids(self, env) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        m = env.model
        root = m.body(env._objects[env.task.target_object].root_body).id
        bodies = _subtree(m, root)
        geoms = np.flatnonzero(np.isin(m.geom_bodyid, bodies))
        dofs = np.asarray(env.robot._ref_joint_vel_indexes, dtype=int)
        return bodies, geoms, dofs

    def on_model(self, env, rng):
        m = env.model
        bodies, geoms, dofs = self._ids(env)
        orig = self.saved(env)
        if not orig:  # the stored model's values, before any episode scaled them
            orig.update({"friction": m.geom_friction[geoms, 0].copy(), "mass": m.body_mass[bodies].copy(),
                         "inertia": m.body_inertia[bodies].copy(), "damping": m.dof_damping[dofs].copy()})
        top = math.log1p(self.spread)
        friction, mass, damping = (float(math.exp(rng.uniform(-top, top))) if top else 1.0 for _ in range(3))
        m.geom_friction[geoms, 0] = orig["friction"] * friction
        m.body_mass[bodies] = orig["mass"] * mass
        m.body_inertia[bodies] = orig["inertia"] * mass
        m.dof_damping[dofs] = orig["damping"] * damping
        return {"friction": friction, "mass": mass, "damping": damping}

    def undo(self, env):
        orig = self.saved(env)
        if not orig:
            return
        bodies, geoms, dofs = self._ids(env)
        env.model.geom_friction[geoms, 0] = orig["friction"]
        env.model.body_mass[bodies] = orig["mass"]
        env.model.body_inertia[bodies] = orig["inertia"]
        env.model.dof_damping[dofs] = orig["damping"]
