"""displacement: move the target object once, mid-rollout, after the history buffer is full."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perturbations.base import Perturbation
from robustbench_sf.registry import PERTURBATIONS


@PERTURBATIONS.register("displacement")
@dataclass(frozen=True)
class Displacement(Perturbation):
    """At control step ``trigger_step`` the target object jumps ``distance`` m in the table plane,
    in a direction drawn uniformly (or ``direction`` rad if set; redrawn while the new place is
    invalid), velocities zeroed. The runner's executed-action history is left as it is (stale)."""

    distance: float = 0.10
    """Jump length (m)."""
    trigger_step: int = 40
    """Control step at which the object moves (the paper: policy step 40, history full)."""
    direction: float | None = None
    """Fixed direction (rad, world frame, 0 = +x) instead of a random one."""
    max_redraws: int = 1000

    name = "displacement"
    changes_physics = True
    acts_mid_rollout = True

    def on_step(self, env, t, rng):
        if t != self.trigger_step:
            return {}
        target = env.task.target_object
        pose = env.body_pose(target)
        for redraws in range(self.max_redraws + 1):
            angle = self.direction if self.direction is not None else float(rng.uniform(-np.pi, np.pi))
            xy = pose[:2] + self.distance * np.array([np.cos(angle), np.sin(angle)])
            if env.task.placement_ok(env, xy) or self.direction is not None:
                break
        else:
            raise RuntimeError(f"displacement: no valid place for {target} {self.distance} m away")
        env.set_object_pose(target, np.array([xy[0], xy[1], pose[2]]), pose[3:])
        return {"step": t, "angle": angle, "offset": (xy - pose[:2]).tolist(), "redraws": redraws}
