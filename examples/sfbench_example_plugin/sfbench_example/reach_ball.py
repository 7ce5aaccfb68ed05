"""reach_ball: bring the gripper to a point just above a ball lying on the table.

A minimal task plugin: a frozen config, the scene's objects, a jittered placement, a success test
and a privileged scripted expert. Units: metres (world frame, table top at z = 0.8 m), radians.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from robosuite.models.objects import BallObject

from robustbench_sf.tasks.base import Expert, Task, TaskConfig, jittered, step_toward

BALL_RADIUS = 0.025  #: m


@dataclass(frozen=True)
class ReachBallConfig(TaskConfig):
    horizon: int = 80
    nominal_xy: tuple[float, float] = (0.05, 0.0)
    train_jitter: float = 0.08
    hover: float = 0.02
    """Goal height (m) of the gripper's reference point above the ball's top."""
    success_radius: float = 0.025
    """Success when the gripper's reference point is this close (m) to the goal point."""
    displace_step: int = 8
    """The expert reaches the ball after ~15 steps, so a displacement must come before that."""


class ReachBall(Task):
    name = "reach_ball"
    config_cls = ReachBallConfig
    target_object = "ball"

    def build_objects(self):
        return [BallObject(name="ball", size=[BALL_RADIUS], rgba=[0.95, 0.75, 0.1, 1.0], density=200)]

    def reset_scene(self, env, rng):
        xy = jittered(self.config.nominal_xy, self.config.train_jitter, rng)
        env.set_object_pose("ball", np.array([xy[0], xy[1], env.rest_height("ball")]), np.array([1.0, 0, 0, 0]))
        return {"ball_xy": xy.tolist()}

    def goal(self, env) -> np.ndarray:
        """(3,) m: the point above the ball the gripper must reach."""
        return env.body_pose("ball")[:3] + [0.0, 0.0, BALL_RADIUS + self.config.hover]

    def is_success(self, env) -> bool:
        return bool(np.linalg.norm(env.eef_pos() - self.goal(env)) < self.config.success_radius)

    def make_expert(self):
        return ReachBallExpert(self)


class ReachBallExpert(Expert):
    """Straight to the goal point at 2 cm per control step, gripper open, orientation nominal."""

    speed = 0.02  #: m per control step

    def __init__(self, task: ReachBall):
        self.task = task

    def act(self, env):
        target = step_toward(env.eef_pos(), self.task.goal(env), self.speed)
        return np.concatenate([target, np.zeros(3), [-1.0]]).astype(np.float32)
