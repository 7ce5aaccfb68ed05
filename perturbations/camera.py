"""camera: move, turn and zoom the policy's camera per episode (a viewpoint shift; visual only)."""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from robustbench_sf.perturbations.base import Perturbation
from robustbench_sf.registry import PERTURBATIONS

_FIELDS = ("cam_pos", "cam_quat", "cam_fovy")


@PERTURBATIONS.register("camera")
@dataclass(frozen=True)
class Camera(Perturbation):
    """The task's camera (``config.camera``) moved by an offset drawn uniformly from
    [-max_shift, max_shift] m per axis, turned by U[0, tilt_per_m * max_shift] rad about a random
    axis, and its vertical field of view changed by U[-1, 1] * fovy_per_m * max_shift degrees.
    One dose, ``max_shift`` (m): turn and zoom grow with it (at 10 cm: up to 0.1 rad and 5
    degrees), and 0 is the nominal camera. Written into the model (``cam_pos``, ``cam_quat``, ``cam_fovy``) before
    the reset, no recompile; the simulator state is untouched, so the expert (which reads state)
    is unaffected and a blind policy's records equal its level 0 records."""

    max_shift: float = 0.05
    """Half-width (m) of the uniform camera position offset per axis (the dose)."""
    tilt_per_m: float = 1.0
    """Largest turn (rad) per metre of ``max_shift``."""
    fovy_per_m: float = 50.0
    """Largest field-of-view change (degrees) per metre of ``max_shift``."""

    name = "camera"
    changes = ("image",)
    dose, dose_max = "max_shift", 0.10
    limits = {"max_shift": (0.0, 0.3), "tilt_per_m": (0.0, 20.0), "fovy_per_m": (0.0, 400.0)}

    def _camera_id(self, env) -> int:
        cid = mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_CAMERA, env.config.camera)
        if cid < 0:
            raise ValueError(f"camera: the task's camera {env.config.camera!r} is not in the model")
        return cid

    def on_model(self, env, rng):
        m, cid = env.model, self._camera_id(env)
        orig = self.saved(env)
        if not orig:  # the untouched camera, before this episode changes it
            orig.update({f: getattr(m, f)[cid].copy() for f in _FIELDS})
        shift = rng.uniform(-self.max_shift, self.max_shift, size=3)
        axis = rng.normal(size=3)
        axis /= max(np.linalg.norm(axis), 1e-9)
        turn = float(rng.uniform(0.0, self.tilt_per_m * self.max_shift))
        zoom = float(rng.uniform(-1.0, 1.0)) * self.fovy_per_m * self.max_shift
        m.cam_pos[cid] = orig["cam_pos"] + shift
        m.cam_quat[cid] = orig["cam_quat"]
        if turn > 0:  # (at dose 0 the stored quaternion, bit for bit)
            w, x, y, z = orig["cam_quat"]
            turned = (Rotation.from_quat([x, y, z, w]) * Rotation.from_rotvec(axis * turn)).as_quat()  # camera frame
            m.cam_quat[cid] = [turned[3], turned[0], turned[1], turned[2]]
        m.cam_fovy[cid] = float(np.clip(orig["cam_fovy"] + zoom, 5.0, 170.0))
        return {"shift": shift.tolist(), "axis": axis.tolist(), "turn": turn, "fovy": float(m.cam_fovy[cid])}

    def undo(self, env):
        orig = self.saved(env)
        if not orig:
            return
        cid = self._camera_id(env)
        for f in _FIELDS:
            getattr(env.model, f)[cid] = orig[f]
