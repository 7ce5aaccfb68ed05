"""distractors: extra objects of drawn shape, size and colour on the table, away from the task (visual only)."""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from robustbench_sf.perturbations.base import Perturbation
from robustbench_sf.registry import PERTURBATIONS

_SHAPES = (mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CYLINDER)
_SHAPE_NAMES = ("box", "sphere", "cylinder")


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance (m) from point ``p`` to the segment ``a``-``b`` (all (2,), table plane)."""
    ab = b - a
    u = float(np.clip((p - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + u * ab)))


@PERTURBATIONS.register("distractors")
@dataclass(frozen=True)
class Distractors(Perturbation):
    """``count`` extra objects on the table top, drawn per episode after the task placed its own:
    each a box, sphere or cylinder (uniform), of half-size U[size_min, size_max] m, a colour
    uniform in the RGB cube, at a point of the +-``extent`` m table square that keeps ``clearance``
    m from every object and marker of the task and from the straight lines the arm takes (the
    gripper's start to the target, the target to each marker), redrawn up to 200 times, else left
    out (the record says how many were placed). Drawn into every frame (the policy's images and
    the videos) as visual-only geoms: they have no physics and are in no mask, so the simulation,
    the expert and a blind policy's records are those of level 0. ``count`` is the dose (0: none)."""

    count: int = 2
    """Distractors per episode (the dose)."""
    size_min: float = 0.015
    """Smallest half-size (m)."""
    size_max: float = 0.03
    """Largest half-size (m)."""
    clearance: float = 0.09
    """Least distance (m) from the task's objects, markers and the arm's straight paths."""
    extent: float = 0.25
    """Half-width (m) of the table square they are placed in, about the table centre."""

    name = "distractors"
    changes = ("image",)
    dose, dose_max = "count", 4
    limits = {"count": (0, 8), "size_min": (0.005, 0.1), "size_max": (0.005, 0.1), "clearance": (0.0, 0.3),
              "extent": (0.05, 0.38)}

    def validate(self) -> None:
        super().validate()
        if self.size_min > self.size_max:
            raise ValueError(f"distractors: size_min {self.size_min} is above size_max {self.size_max}")

    def _keep_out(self, env) -> tuple[list[np.ndarray], list[tuple[np.ndarray, np.ndarray]]]:
        """Points (object and marker centres) and segments (the arm's paths) to keep clear of, xy (m)."""
        target = env.body_pose(env.task.target_object)[:2]
        markers = [env.model.body_pos[b, :2].copy() for b in env._table_bodies[1:]]
        points = [env.body_pose(name)[:2] for name in env._objects] + markers
        segments = [(env.eef_pos()[:2], target)] + [(target, m) for m in markers]
        return points, segments

    def on_reset(self, env, rng):
        points, segments = self._keep_out(env)
        geoms, drawn = [], []
        for _ in range(int(self.count)):
            shape = int(rng.integers(len(_SHAPES)))
            half = float(rng.uniform(self.size_min, self.size_max))
            rgba = [*rng.uniform(0.0, 1.0, size=3).tolist(), 1.0]
            for _try in range(200):
                xy = rng.uniform(-self.extent, self.extent, size=2)
                clear = [np.linalg.norm(xy - p) for p in points] + [_segment_distance(xy, a, b) for a, b in segments]
                if min(clear) >= self.clearance + half:
                    break
            else:
                continue
            size = [half, half, half] if shape != 2 else [half, half, 0.0]  # cylinder: radius, half-height
            geoms.append({"type": _SHAPES[shape], "size": size, "rgba": rgba,
                          "pos": [float(xy[0]), float(xy[1]), env.table_top_z() + half]})
            drawn.append({"shape": _SHAPE_NAMES[shape], "half_size": half, "xy": xy.tolist(), "rgba": rgba[:3]})
            points.append(xy)  # and keep clear of each other
        env.set_extra_geoms(geoms)
        return {"placed": len(drawn), "distractors": drawn}

    def undo(self, env):
        env.set_extra_geoms([])
