"""init_joints: randomise the arm's initial joint configuration (Level 3)."""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from robustbench_sf.perturbations.base import Perturbation
from robustbench_sf.registry import PERTURBATIONS


@PERTURBATIONS.register("init_joints")
@dataclass(frozen=True)
class InitJoints(Perturbation):
    """Home pose + Gaussian noise N(0, std^2) per joint (rad), clipped to the joint limits minus a
    margin; draws that put the arm in contact with anything are redrawn (count recorded)."""

    std: float = 0.1
    """Standard deviation (rad) of the per-joint noise."""
    limit_margin: float = 0.05
    """Keep this far (rad) inside each joint limit."""
    max_redraws: int = 100

    name = "init_joints"
    changes = ("arm", "image")
    dose, dose_max = "std", 0.1
    limits = {"std": (0.0, 1.0), "limit_margin": (0.0, 0.5), "max_redraws": (0, 100_000)}
    changes_physics = True

    def on_reset(self, env, rng):
        home = env.arm_qpos()
        limits = env.arm_joint_limits()
        lo, hi = limits[:, 0] + self.limit_margin, limits[:, 1] - self.limit_margin
        for redraws in range(self.max_redraws + 1):
            q = np.clip(home + rng.normal(0.0, self.std, size=home.shape), lo, hi)
            env.set_arm_qpos(q)
            if not arm_in_contact(env):
                break
        else:
            raise RuntimeError("init_joints: every draw put the arm in contact")
        return {"qpos": q.tolist(), "redraws": redraws}


def arm_in_contact(env) -> bool:
    """Whether any robot or gripper geom touches another geom (after mj_forward)."""
    model, data = env.model, env.data
    for i in range(data.ncon):
        c = data.contact[i]
        for g in (c.geom1, c.geom2):
            body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, model.geom_bodyid[g]) or ""
            if body.startswith(("robot", "gripper")):
                return True
    return False
