"""pick_cube: grasp a 4 cm cube and lift it.

Success: the cube's centre is more than ``lift_height`` (5 cm) above its resting height, which
only a grasp can do (a nudge or a tip-over moves it by 2 cm at most).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from robosuite.models.objects import BoxObject

from robustbench_sf.registry import TASKS
from robustbench_sf.tasks.base import Expert, Task, TaskConfig, jittered, step_toward

CUBE_HALF = 0.02  #: m


@dataclass(frozen=True)
class PickCubeConfig(TaskConfig):
    horizon: int = 200
    nominal_xy: tuple[float, float] = (0.0, 0.0)
    lift_height: float = 0.05
    """Success when the cube centre is this far (m) above its resting height."""


@TASKS.register("pick_cube")
class PickCube(Task):
    name = "pick_cube"
    config_cls = PickCubeConfig
    target_object = "cube"
    instruction = "pick up the red cube"

    def build_objects(self):
        return [BoxObject(name="cube", size=[CUBE_HALF] * 3, rgba=[0.85, 0.12, 0.1, 1.0], density=500,
                          friction=(1.5, 0.005, 0.0001))]

    def reset_scene(self, env, rng):
        xy = jittered(self.config.nominal_xy, self.config.train_jitter, rng)
        env.set_object_pose("cube", np.array([xy[0], xy[1], env.rest_height("cube")]), np.array([1.0, 0, 0, 0]))
        return {"cube_xy": xy.tolist()}

    def is_success(self, env) -> bool:
        return env.body_pose("cube")[2] > env.rest_height("cube") + self.config.lift_height

    def make_expert(self):
        return PickCubeExpert(self)


class PickCubeExpert(Expert):
    """Hover over the cube, descend with the gripper open, close, lift. Tracks the cube until it closes."""

    speed = 0.02  #: m per control step
    hover = 0.10  #: m above the cube centre

    def __init__(self, task: PickCube):
        self.task = task

    def reset(self, env):
        self.phase, self.count = 0, 0

    def act(self, env):
        eef, cube = env.eef_pos(), env.body_pose("cube")[:3]
        grip = -1.0
        if self.phase == 0:  # hover above the cube
            goal = cube + [0.0, 0.0, self.hover]
            if np.linalg.norm(goal - eef) < 0.01:
                self.phase = 1
        if self.phase == 1:  # descend onto it, staying centred
            goal = cube + [0.0, 0.0, -0.002]
            if np.linalg.norm(eef[:2] - cube[:2]) > 0.02:
                self.phase = 0
            elif abs(eef[2] - goal[2]) < 0.008:
                self.phase, self.count = 2, 0
        if self.phase == 2:  # close the fingers
            goal, grip = eef, 1.0
            self.count += 1
            if self.count >= 6:
                self.phase = 3
        if self.phase == 3:  # lift
            goal, grip = cube + [0.0, 0.0, 0.15], 1.0
            if env.gripper_width() < 0.01:  # closed on nothing: start over
                self.phase = 0
        target = step_toward(eef, goal, self.speed)
        return np.concatenate([target, np.zeros(3), [grip]]).astype(np.float32)
