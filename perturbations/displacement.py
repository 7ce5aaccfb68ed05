"""displacement: move the target object once, mid-rollout, after the history buffer is full."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robustbench_sf.perturbations.base import Perturbation
from robustbench_sf.perturbations.placement import place_by_draws
from robustbench_sf.registry import PERTURBATIONS


@PERTURBATIONS.register("displacement")
@dataclass(frozen=True)
class Displacement(Perturbation):
    """At control step ``trigger_step`` (default: the task's ``displace_step``) the target object
    jumps ``distance`` m in the table plane,
    in a direction drawn uniformly (or ``direction`` rad if set), redrawn while the new place is
    outside the workspace or touches the robot; velocities zeroed. The runner's executed-action
    history is left as it is (stale)."""

    distance: float = 0.10
    """Jump length (m)."""
    trigger_step: int | None = None
    """Control step at which the object moves; None = the task's ``displace_step`` (history full,
    before the first contact; the paper moves it at policy step 40)."""
    direction: float | None = None
    """Fixed direction (rad, world frame, 0 = +x) instead of a random one."""
    max_redraws: int = 1000

    name = "displacement"
    changes = ("target", "image")
    dose, dose_max = "distance", 0.15
    limits = {"distance": (0.0, 0.5), "trigger_step": (0, 100_000), "direction": (-7.0, 7.0),
              "max_redraws": (0, 100_000)}
    changes_physics = True
    acts_mid_rollout = True

    def validate(self) -> None:
        super().validate()
        if self.trigger_step is not None and (isinstance(self.trigger_step, bool)
                                              or not isinstance(self.trigger_step, int)):
            raise ValueError(f"displacement: trigger_step must be an integer control step, got {self.trigger_step!r} "
                             f"(a fractional step never comes)")

    def on_step(self, env, t, rng):
        trigger = env.task.config.displace_step if self.trigger_step is None else self.trigger_step
        if t != trigger or self.distance == 0:  # a jump of 0 m is no jump (not a teleport to rest)
            return {}
        start = env.body_pose(env.task.target_object)[:2]
        angles = []

        def draw(k):
            fixed = self.direction is not None
            angles.append(float(self.direction) if fixed else float(rng.uniform(-np.pi, np.pi)))
            return start + self.distance * np.array([np.cos(angles[-1]), np.sin(angles[-1])])

        xy, redraws = place_by_draws(env, draw, 0 if self.direction is not None else self.max_redraws,
                                     "displacement")
        return {"step": t, "angle": angles[-1], "offset": (xy - start).tolist(), "redraws": redraws}
