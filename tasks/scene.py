"""A robosuite manipulation env (Panda, OSC pose controller, table arena) holding a task's objects.

The task supplies its MJCF objects and decides placements; this class only wires robosuite.
Soft resets (``hard_reset=False``) keep the compiled model, so runtime model edits survive.
"""
from __future__ import annotations

import copy
import xml.etree.ElementTree as ET
from typing import Sequence

import numpy as np
from robosuite.controllers import load_composite_controller_config
from robosuite.environments.manipulation.manipulation_env import ManipulationEnv
from robosuite.models.arenas import TableArena
from robosuite.models.objects import MujocoObject
from robosuite.models.tasks import ManipulationTask

TABLE_SIZE = (0.8, 0.8, 0.05)  #: table top full size (m)
TABLE_TOP_Z = 0.8  #: table surface height (m); table centre is at world (0, 0)
BACKGROUND_MATERIALS = ("floorplane", "walls_mat", "table_ceramic", "table_legs_metal")
"""The arena's materials for floor, walls, table top and legs: what a background swap re-textures."""
CAMERA_NAME = "front"  #: sfbench's policy camera: high across the table, facing the robot
CAMERA_POS = (0.35, 0.0, 1.6)  #: m, world; 68 deg elevation, so both table axes read in the image
CAMERA_TARGET = (0.0, 0.0, 0.8)  #: m, the point the camera looks at (table centre)
CAMERA_FOVY = 32.0  #: degrees: the table top fills the frame; at 84 px a target on the table moves
#: >= 1.47 px per cm along x and >= 1.6 px per cm along y anywhere in the +-0.17 m workspace
#: (``benchmarks/camera_resolution.py``); the old 48 deg view gave 0.5-1 px per cm


def look_at_camera(name: str, pos, target, fovy: float) -> ET.Element:
    """An MJCF <camera> at ``pos`` looking at ``target`` (m, world) with world z up in the image."""
    pos, target = np.asarray(pos, float), np.asarray(target, float)
    forward = (target - pos) / np.linalg.norm(target - pos)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    fmt = lambda v: " ".join(f"{x:.6f}" for x in v)  # noqa: E731
    return ET.Element("camera", name=name, mode="fixed", pos=fmt(pos), xyaxes=f"{fmt(right)} {fmt(up)}",
                      fovy=str(fovy))


def absolute_osc_config() -> dict:
    """robosuite's BASIC Panda config with the arm on OSC_POSE taking absolute world-frame targets."""
    cfg = copy.deepcopy(load_composite_controller_config(controller="BASIC", robot="Panda"))
    arm = cfg["body_parts"]["right"]
    arm.update(input_type="absolute", input_ref_frame="world", kp=150, damping_ratio=1.0)
    return cfg


class TableScene(ManipulationEnv):
    """Panda at the table with ``objects``; no robosuite cameras or observables beyond proprio."""

    def __init__(self, objects: Sequence[MujocoObject], markers: Sequence = (), control_freq: int = 20,
                 horizon: int = 1000):
        self._objects = list(objects)
        self._markers = list(markers)
        self.table_offset = np.array((0.0, 0.0, TABLE_TOP_Z))
        super().__init__(
            robots="Panda",
            controller_configs=absolute_osc_config(),
            base_types="default",
            gripper_types="default",
            initialization_noise=None,
            use_camera_obs=False,
            has_renderer=False,
            has_offscreen_renderer=False,
            control_freq=control_freq,
            lite_physics=True,
            horizon=horizon,
            ignore_done=True,
            hard_reset=False,
        )

    def _load_model(self):
        super()._load_model()
        robot = self.robots[0].robot_model
        robot.set_base_xpos(robot.base_xpos_offset["table"](TABLE_SIZE[0]))
        arena = TableArena(table_full_size=TABLE_SIZE, table_friction=(1.0, 5e-3, 1e-4),
                           table_offset=self.table_offset)
        arena.set_origin([0, 0, 0])
        arena.worldbody.append(look_at_camera(CAMERA_NAME, CAMERA_POS, CAMERA_TARGET, CAMERA_FOVY))
        for marker in self._markers:
            arena.worldbody.append(marker)
        self.model = ManipulationTask(mujoco_arena=arena, mujoco_robots=[robot], mujoco_objects=self._objects)

    def reward(self, action=None) -> float:
        return 0.0

    def _check_success(self) -> bool:
        return False
