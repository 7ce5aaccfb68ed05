"""camera_shift: move the policy camera by a random offset before the episode (visual only)."""
from __future__ import annotations

from dataclasses import dataclass

from robustbench_sf.api import Perturbation


@dataclass(frozen=True)
class CameraShift(Perturbation):
    """Camera position offset U[-max_offset, max_offset] m per axis; orientation unchanged."""

    max_offset: float = 0.05
    """Half-width (m) of the offset per axis."""

    name = "camera_shift"
    changes = ("image",)
    dose, dose_max = "max_offset", 0.05
    limits = {"max_offset": (0.0, 0.3)}

    def on_model(self, env, rng):
        cam = env.model.camera(env.config.camera).id
        saved = self.saved(env)  # undo notes live on the perturbation, never on the env
        saved.setdefault("cam_pos", env.model.cam_pos[cam].copy())
        offset = rng.uniform(-self.max_offset, self.max_offset, size=3)
        env.model.cam_pos[cam] = saved["cam_pos"] + offset
        return {"offset": offset.tolist()}

    def undo(self, env):
        saved = self.saved(env)
        if saved:
            env.model.cam_pos[env.model.camera(env.config.camera).id] = saved["cam_pos"]
        self.forget(env)
