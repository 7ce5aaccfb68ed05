"""inference_delay: the scene moves on while the policy computes (a fixed delay in control steps)."""
from __future__ import annotations

from dataclasses import dataclass

from robustbench_sf.perturbations.base import Perturbation
from robustbench_sf.registry import PERTURBATIONS


@PERTURBATIONS.register("inference_delay")
@dataclass(frozen=True)
class InferenceDelay(Perturbation):
    """Each time the policy is asked for a chunk, the env first advances ``steps`` control steps
    holding the last executed action (before the first chunk: the policy's pad action, i.e. stay
    put), then executes the chunk from its start: the observation the chunk was computed from is
    ``steps`` steps old when its first action runs. At the tasks' 20 Hz control rate one step is
    50 ms, so a policy whose act() takes 100 ms on the robot's computer is ``steps = 2``. The
    delay is declared, not measured, so records stay a function of their key (a measured act()
    time would make them depend on the machine)."""

    steps: int = 2
    """Control steps held before each new chunk takes effect (the dose)."""

    name = "inference_delay"
    changes = ("timing",)
    dose, dose_max = "steps", 2
    """dose_max 2: the scripted expert replans every step, so k steps of delay make its episode k + 1
    times longer; at 4 it ran out of push_cube's horizon in 3 of 5 episodes."""
    limits = {"steps": (0, 50)}

    def delay_steps(self) -> int:
        return self.steps
