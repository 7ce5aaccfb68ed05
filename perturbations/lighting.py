"""lighting: change light direction, intensity, colour and ambient level (Level 2)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from robustbench_sf.perturbations.base import Perturbation
from robustbench_sf.registry import PERTURBATIONS

_FIELDS = ("light_dir", "light_pos", "light_diffuse", "light_ambient", "light_specular")


@PERTURBATIONS.register("lighting")
@dataclass(frozen=True)
class Lighting(Perturbation):
    """Per light: direction tilted by up to ``max_tilt`` rad about a random horizontal axis,
    diffuse intensity scaled by U[intensity_min, intensity_max], a colour tint with each channel
    scaled by U[1 - tint, 1], ambient level U[0, ambient_max]; the headlight's ambient and diffuse
    scaled and tinted alike (with its own draws). Only the model's light parameters change; the
    simulator state is untouched."""

    max_tilt: float = 0.6
    """Largest tilt (rad) of each light's direction."""
    intensity_min: float = 0.2
    intensity_max: float = 0.9
    """Intensity scale range. Dimming only: the nominal scene lights the table top to the clip level
    from the policy's top-down view, so a brighter draw would change nothing visible (measured: with
    0.35-1.6 half the draws left > 95 % of the background pixels unchanged)."""
    tint: float = 0.35
    """Largest per-channel colour reduction (fraction)."""
    ambient_max: float = 0.1

    name = "lighting"
    changes = ("image",)
    limits = {"max_tilt": (0.0, 1.6), "intensity_min": (0.0, 5.0), "intensity_max": (0.0, 5.0), "tint": (0.0, 1.0),
              "ambient_max": (0.0, 1.0)}

    def validate(self) -> None:
        super().validate()
        if self.intensity_min > self.intensity_max:
            raise ValueError(f"lighting: intensity_min {self.intensity_min} > intensity_max {self.intensity_max}")

    def on_model(self, env, rng):
        m = env.model
        orig = self.saved(env)
        if not orig:  # the untouched lights, before this episode changes them
            orig.update({f: getattr(m, f).copy() for f in _FIELDS})
            orig["head_diffuse"] = np.array(m.vis.headlight.diffuse)
            orig["head_ambient"] = np.array(m.vis.headlight.ambient)
        drawn = []
        for i in range(m.nlight):
            axis = np.array([*rng.normal(size=2), 0.0])
            axis /= max(np.linalg.norm(axis), 1e-9)
            tilt = float(rng.uniform(0, self.max_tilt))
            direction = Rotation.from_rotvec(axis * tilt).apply(orig["light_dir"][i])
            scale = float(rng.uniform(self.intensity_min, self.intensity_max))
            tint = 1.0 - rng.uniform(0, self.tint, size=3)
            ambient = float(rng.uniform(0, self.ambient_max))
            m.light_dir[i] = direction
            m.light_diffuse[i] = np.clip(orig["light_diffuse"][i] * scale * tint, 0, 1)
            m.light_specular[i] = np.clip(orig["light_specular"][i] * scale, 0, 1)
            m.light_ambient[i] = ambient * tint
            drawn.append({"tilt": tilt, "axis": axis[:2].tolist(), "intensity": scale, "tint": tint.tolist(),
                          "ambient": ambient})
        head = float(rng.uniform(self.intensity_min, self.intensity_max))
        head_tint = 1.0 - rng.uniform(0, self.tint, size=3)  # the headlight is tinted too: from above
        m.vis.headlight.diffuse = np.clip(orig["head_diffuse"] * head * head_tint, 0, 1)  # it lights
        m.vis.headlight.ambient = np.clip(orig["head_ambient"] * head * head_tint, 0, 1)  # most of the table
        return {"lights": drawn, "headlight": head, "headlight_tint": head_tint.tolist()}

    def undo(self, env):
        orig = self.saved(env)
        if not orig:
            return
        for f in _FIELDS:
            getattr(env.model, f)[...] = orig[f]
        env.model.vis.headlight.diffuse = orig["head_diffuse"]
        env.model.vis.headlight.ambient = orig["head_ambient"]
        self.forget(env)
