"""camera_shift: move the policy camera by a random offset before the episode (visual only)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robustbench_sf.perturbations.base import Perturbation


@dataclass(frozen=True)
class CameraShift(Perturbation):
    """Camera position offset U[-max_offset, max_offset] m per axis; orientation unchanged."""

    max_offset: float = 0.05

    name = "camera_shift"

    def on_model(self, env, rng):
        cam = env.model.camera(env.config.camera).id
        if not hasattr(env, "_original_cam_pos"):
            env._original_cam_pos = env.model.cam_pos[cam].copy()
        offset = rng.uniform(-self.max_offset, self.max_offset, size=3)
        env.model.cam_pos[cam] = env._original_cam_pos + offset
        return {"offset": offset.tolist()}

    def undo(self, env):
        if hasattr(env, "_original_cam_pos"):
            env.model.cam_pos[env.model.camera(env.config.camera).id] = env._original_cam_pos
