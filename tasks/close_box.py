"""close_box: shut a hinged box lid that starts open just past upright (~96 degrees).

The box stands in one of three lanes across the table (left, centre, right, 15 cm apart, drawn
per episode), its hinge on the robot side; the lid only shuts when pushed over from the hinge
side, and a push in the wrong lane misses the 16 cm lid. So where to push has to be read from the
image: a fixed motion closes the centre lane's boxes and no other (``benchmarks/blind_motion.py``).

Success: hinge angle below 0.1 rad (5.7 deg): the lid's free edge is then within 1.6 cm of the
rim, i.e. visibly shut, while the lid resting on the walls reads ~0 rad (contact margins).

Version history (records say which version made them; versions are never pooled). This is
version 3; docs/results/close_box_sighted_ceiling.md has what each one measured.
2: the hinge's friction is 0.01 N m (was 0.10): the lid stays open past upright, but once tipped
   below ~83 deg it falls shut under its own weight, so a policy has to tip the lid over, not ride
   the whole contact-rich arc down.
3: three lanes with the hinge on the robot side, instead of one spot with the hinge turned to the
   robot, the left or the right. Learned policies closed robot-side lids (FM-DiT 91 %) but not the
   sideways ones (13-22 %), and the blind control learned the robot-side motion (77 % of those).
4, 5 (tried, not kept): six spots (two rows by the three lanes), with version 3's lid (4) or
   version 1's (5). Quick FM-DiT against its blind control: 88 vs 48 % (4), 62 vs 37 % (5),
   against version 3's 100 vs 52 %.
"""
from __future__ import annotations

from dataclasses import dataclass
from importlib.resources import files

import numpy as np
from robosuite.models.objects import MujocoXMLObject

from robustbench_sf.registry import TASKS
from robustbench_sf.tasks.base import Expert, Task, TaskConfig, jittered, step_toward

LID_LENGTH = 0.16  #: m, hinge to free edge
BOX_HEIGHT = 0.07  #: m, box bottom to hinge axis


@dataclass(frozen=True)
class CloseBoxConfig(TaskConfig):
    horizon: int = 200
    nominal_xy: tuple[float, float] = (0.10, 0.0)
    train_jitter: float = 0.02
    """Half-width (m) of the uniform jitter of the box centre about its lane, per axis."""
    lanes: tuple[float, ...] = (-0.15, 0.0, 0.15)
    """Box-centre y offsets (m) from ``nominal_xy``, one drawn per episode with equal probability:
    far enough apart that a push aimed at one lane misses a lid in another, hand included (13 cm
    apart was not: the expert's centre-lane motion closed some side-lane lids; 15 cm closes none)."""
    workspace: tuple[float, float, float, float] = (0.0, 0.19, -0.19, 0.19)
    """Box centre range (m); nearer the robot the open lid would start against the gripper."""
    displace_step: int = 16
    """The expert first touches a robot-side lid at step 22 (``benchmarks/expert_conditions.py``)."""
    open_angle: float = 1.68
    """Initial lid angle (rad); ~96 deg, just past upright: pressing down on the box does not shut
    it, only a push on the lid's outer face from the hinge side does. The hinge's friction holds the
    lid open here; pushed below ~83 deg it falls shut."""
    open_jitter: float = 0.05
    """Half-width (rad) of the uniform jitter of the initial lid angle."""
    success_angle: float = 0.10
    """Lid counts as closed below this hinge angle (rad)."""
    hinge_sides: tuple[float, ...] = (0.0,)
    """Box yaws (rad) drawn with equal probability per episode: 0 = hinge on the robot side,
    +-pi/2 = hinge on the left/right side (versions 1 and 2 drew all three; the arm cannot reach round
    a hinge facing away)."""
    yaw_jitter: float = 0.25
    """Half-width (rad) of the uniform jitter added to the drawn yaw."""


@TASKS.register("close_box")
class CloseBox(Task):
    name = "close_box"
    version = 3
    config_cls = CloseBoxConfig
    target_object = "box"
    instruction = "close the lid of the box"
    hinge_joint = "box_hinge"

    def build_objects(self):
        path = str(files("robustbench_sf.tasks") / "assets" / "hinged_box.xml")
        return [MujocoXMLObject(path, name="box", joints=[dict(type="free", damping="0.0005")],
                                obj_type="all", duplicate_collision_geoms=True)]

    def reset_scene(self, env, rng):
        lanes = self.config.lanes
        lane = int(rng.integers(len(lanes)))
        xy = jittered(self.config.nominal_xy, self.config.train_jitter, rng) + np.array([0.0, lanes[lane]])
        angle = float(self.config.open_angle + rng.uniform(-self.config.open_jitter, self.config.open_jitter))
        sides = self.config.hinge_sides
        yaw = float(sides[rng.integers(len(sides))] + rng.uniform(-self.config.yaw_jitter, self.config.yaw_jitter))
        quat = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
        env.set_object_pose("box", np.array([xy[0], xy[1], env.rest_height("box")]), quat)
        env.set_joint_qpos(self.hinge_joint, angle)
        return {"box_xy": xy.tolist(), "lane": lane, "lid_angle": angle, "box_yaw": yaw}

    def lid_angle(self, env) -> float:
        return env.joint_qpos(self.hinge_joint)

    def is_success(self, env) -> bool:
        return self.lid_angle(env) < self.config.success_angle

    def hinge_frame(self, env) -> tuple[np.ndarray, np.ndarray]:
        """World position (m) of the hinge axis centre (the hinged top edge of the box) and the unit
        table-plane direction from the hinge across the closed lid."""
        box = env.body_pose("box")
        w, _, _, z = box[3:]
        yaw = 2.0 * np.arctan2(z, w)  # the box only ever turns about world z
        across = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        return box[:3] - 0.08 * across + np.array([0.0, 0.0, BOX_HEIGHT]), across

    def hinge_pos(self, env) -> np.ndarray:
        return self.hinge_frame(env)[0]

    def make_expert(self):
        return CloseBoxExpert(self)


class CloseBoxExpert(Expert):
    """Come in above the hinge, then sweep the closed gripper down along an arc that rides on the
    lid's outer face (the lid falls shut ahead of it once tipped past ~83 deg), and press it shut."""

    radius = 0.13  #: m, arc radius about the hinge where the fingertips touch the lid
    speed = 0.02  #: m per control step (0.4 m/s at 20 Hz)

    def __init__(self, task: CloseBox):
        self.task = task

    clearance = 0.24  #: m above the hinge to retreat to when the box has moved
    transit = 0.21  #: m above the hinge for moves across the box (the open lid's top is ~0.15 up)

    def reset(self, env):
        self.phase = 0
        self.phi = None
        self.last_hinge = self.task.hinge_pos(env)

    def act(self, env):
        eef = env.eef_pos()
        hinge, across = self.task.hinge_frame(env)
        lid = self.task.lid_angle(env)
        if np.linalg.norm(hinge - self.last_hinge) > 0.01:  # the box was moved: back off, start over
            self.phase = -1
        self.last_hinge = hinge
        if self.phase == -1:
            goal = np.array([eef[0], eef[1], hinge[2] + self.clearance])
            if eef[2] > hinge[2] + self.clearance - 0.02:
                self.phase = 0

        def arc(phi, r=self.radius):
            return hinge + r * np.cos(phi) * across + np.array([0.0, 0.0, r * np.sin(phi) + 0.012])

        if self.phase == 0:  # above the lid's outer side, clear of its free edge
            goal = arc(max(lid, 1.0) + 0.45, self.radius + 0.04)
            if np.linalg.norm((goal - eef)[:2]) > 0.03:  # travel above the open lid, never through it
                goal = np.array([goal[0], goal[1], max(goal[2], hinge[2] + self.transit)])
            if np.linalg.norm(goal - eef) < 0.015:
                self.phase, self.phi = 1, max(lid, 1.0) + 0.35
        if self.phase == 1:  # sweep: follow the arc downward, never ahead of the contact by much
            self.phi = max(0.05, self.phi - 0.06)
            goal = arc(min(self.phi, lid + 0.25))
            if lid < 0.5 * self.task.config.success_angle or self.phi <= 0.05:
                self.phase = 2
        if self.phase == 2:  # press the lid shut and stay
            goal = arc(0.0, self.radius - 0.03) + np.array([0.0, 0.0, 0.005])
        target = step_toward(eef, goal, self.speed)
        return np.concatenate([target, np.zeros(3), [1.0]]).astype(np.float32)
