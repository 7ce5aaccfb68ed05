"""sensor_noise: what the camera and the joint encoders report is noisy (after rendering)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robustbench_sf.perturbations.base import Perturbation
from robustbench_sf.registry import PERTURBATIONS


@PERTURBATIONS.register("sensor_noise")
@dataclass(frozen=True)
class SensorNoise(Perturbation):
    """Every frame the policy sees gets i.i.d. Gaussian pixel noise of std ``pixel_std`` (in 0-255
    intensity units, clipped to uint8), after an exposure gain drawn per frame from
    U[1 - exposure, 1 + exposure] (flicker); every proprioceptive state gets Gaussian noise of std
    ``state_std`` (m for the position, rad for the rotation vector, m for the gripper opening).
    Applied after rendering (``on_observation``): the simulation, the recorded videos and the
    privileged expert are untouched; fresh draws every step from the perturbation's own stream."""

    pixel_std: float = 8.0
    """Std of the per-pixel, per-channel noise (0-255 units; the dose)."""
    exposure: float = 0.0
    """Half-width of the per-frame exposure gain around 1."""
    state_std: float = 0.0
    """Std of the proprioceptive noise (m, rad)."""

    name = "sensor_noise"
    changes = ("image",)
    dose, dose_max = "pixel_std", 32.0
    identity = {"pixel_std": 0.0, "exposure": 0.0, "state_std": 0.0}
    limits = {"pixel_std": (0.0, 128.0), "exposure": (0.0, 1.0), "state_std": (0.0, 0.5)}

    def on_observation(self, obs, rng):
        out = dict(obs)
        if self.pixel_std or self.exposure:
            image = obs["image"].astype(np.float32)
            if self.exposure:
                image *= float(rng.uniform(1 - self.exposure, 1 + self.exposure))
            if self.pixel_std:
                image += rng.normal(0.0, self.pixel_std, size=image.shape).astype(np.float32)
            out["image"] = np.clip(np.rint(image), 0, 255).astype(np.uint8)
        if self.state_std:
            out["state"] = (obs["state"] + rng.normal(0.0, self.state_std, size=obs["state"].shape)).astype(
                np.float32)
        return out
