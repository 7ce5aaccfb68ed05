"""push_cube: push a 4 cm cube into a round target region marked on the table.

Success: the cube's centre is within ``success_radius`` (3 cm) of the target centre in the table
plane; the marked disc has a 4 cm radius, so a success is a cube sitting visibly inside it.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
from robosuite.models.objects import BoxObject

from robustbench_sf.registry import TASKS
from robustbench_sf.tasks.base import Expert, Task, TaskConfig, jittered, step_toward
from robustbench_sf.tasks.rotations import yaw_rotvec
from robustbench_sf.tasks.scene import TABLE_TOP_Z

CUBE_HALF = 0.02  #: m


@dataclass(frozen=True)
class PushCubeConfig(TaskConfig):
    horizon: int = 300
    nominal_xy: tuple[float, float] = (-0.08, 0.0)
    target_xy: tuple[float, float] = (0.10, 0.0)
    """Centre of the target region (m, table plane); fixed, the cube is what perturbations move."""
    target_radius: float = 0.04
    """Radius (m) of the marked disc."""
    success_radius: float = 0.03
    """Success when the cube centre is this close (m) to the target centre."""
    displace_step: int = 32
    """The expert first moves the cube at step 38 at the earliest."""
    min_start_distance: float = 0.09
    """Placements closer than this (m) to the target are invalid (the task would be solved already)."""


@TASKS.register("push_cube")
class PushCube(Task):
    name = "push_cube"
    config_cls = PushCubeConfig
    target_object = "cube"
    instruction = "push the cube into the green circle"

    def build_objects(self):
        return [BoxObject(name="cube", size=[CUBE_HALF] * 3, rgba=[0.1, 0.3, 0.85, 1.0], density=300,
                          friction=(0.6, 0.005, 0.0001))]

    def build_markers(self):
        x, y = self.config.target_xy
        body = ET.Element("body", name="push_target", pos=f"{x} {y} {TABLE_TOP_Z + 0.0006}")
        ET.SubElement(body, "geom", name="push_target_disc", type="cylinder",
                      size=f"{self.config.target_radius} 0.0005",
                      rgba="0.1 0.75 0.2 1", contype="0", conaffinity="0", group="1")
        return [body]

    def reset_scene(self, env, rng):
        xy = jittered(self.config.nominal_xy, self.config.train_jitter, rng)
        env.set_object_pose("cube", np.array([xy[0], xy[1], env.rest_height("cube")]), np.array([1.0, 0, 0, 0]))
        return {"cube_xy": xy.tolist()}

    def distance_to_target(self, env) -> float:
        return float(np.linalg.norm(env.body_pose("cube")[:2] - np.asarray(self.config.target_xy)))

    def is_success(self, env) -> bool:
        return self.distance_to_target(env) < self.config.success_radius

    def placement_ok(self, env, xy) -> bool:
        far = np.linalg.norm(np.asarray(xy) - np.asarray(self.config.target_xy)) >= self.config.min_start_distance
        return super().placement_ok(env, xy) and bool(far)

    def make_expert(self):
        return PushCubeExpert(self)


class PushCubeExpert(Expert):
    """Push along the cube's face normals, one axis at a time (flat-face pushes do not drift):
    line up behind the face at a safe height, drop, push until that coordinate matches the target,
    lift, repeat for the other axis. Re-plans from the cube's current pose every step."""

    speed = 0.015  #: m per control step while pushing
    contact = CUBE_HALF + 0.012  #: m from the cube centre to the fingertip centre at contact
    push_z = 0.018  #: m above the table top for the fingertips
    tolerance = 0.01  #: m, per-axis error at which a leg is done
    yaw_rate = 0.06  #: rad per control step

    def __init__(self, task: PushCube):
        self.task = task

    def reset(self, env):
        self.phase, self.axis = 0, None
        self.yaw = 0.0

    def _leg(self, cube_pose: np.ndarray) -> tuple[np.ndarray, float]:
        """Push direction (3,) along a face normal and the remaining distance (m) along it."""
        w, x, y, z = cube_pose[3:]
        yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        axes = [np.array([np.cos(yaw), np.sin(yaw), 0.0]), np.array([-np.sin(yaw), np.cos(yaw), 0.0])]
        err = np.array([*self.task.config.target_xy, 0.0]) - np.array([*cube_pose[:2], 0.0])
        comps = [float(err @ a) for a in axes]
        if self.axis is None or abs(comps[self.axis]) < self.tolerance:
            self.axis = int(np.argmax(np.abs(comps)))
        c = comps[self.axis]
        return np.sign(c) * axes[self.axis], abs(c)

    def act(self, env):
        eef, pose = env.eef_pos(), env.body_pose("cube")
        cube = pose[:3]
        d, remaining = self._leg(pose)
        behind = cube - d * (self.contact + 0.015)
        behind[2] = env.table_top_z() + self.push_z
        speed = 0.025
        if self.phase == 0:  # above the standoff point
            goal = behind + [0.0, 0.0, 0.08]
            if np.linalg.norm(goal[:2] - eef[:2]) < 0.012:
                self.phase = 1
        if self.phase == 1:  # drop behind the face
            goal = behind
            if abs(goal[2] - eef[2]) < 0.008 and abs(self.yaw - np.arctan2(d[1], d[0]) % np.pi) % np.pi < 0.1:
                self.phase = 2
        if self.phase == 2:  # push along the face normal, steering onto the face centre line
            rel = eef[:2] - cube[:2]
            along = float(rel @ d[:2])
            lateral = float(np.linalg.norm(rel - along * d[:2]))
            if lateral > 0.015 or along > -CUBE_HALF or remaining < self.tolerance:
                self.phase = 3
            advance = float(np.clip(remaining, 0.0, 0.03)) if lateral < 0.006 else 0.0
            goal = cube - d * self.contact + d * advance
            goal[2] = env.table_top_z() + self.push_z
            speed = float(np.clip(0.3 * remaining, 0.004, self.speed))  # slow down near the target
        if self.phase == 3:  # leg done or off the line: lift, then line up again
            goal = eef.copy()
            goal[2] = env.table_top_z() + self.push_z + 0.09
            if eef[2] > env.table_top_z() + self.push_z + 0.07:
                self.phase = 0
        target_pos = step_toward(eef, goal, speed)
        # Present the closed fingers' broad side to the face: fingers open across the push direction.
        # Rate-limited (OSC takes large rotation jumps through odd arm postures).
        yaw = np.arctan2(d[1], d[0]) % np.pi
        if yaw > 0.75 * np.pi:
            yaw -= np.pi
        self.yaw += float(np.clip(yaw - self.yaw, -self.yaw_rate, self.yaw_rate))
        return np.concatenate([target_pos, yaw_rotvec(self.yaw), [1.0]]).astype(np.float32)
