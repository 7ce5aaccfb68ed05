"""The task contract: a frozen config, MJCF objects, a nominal placement, a success test, an expert.

Units: metres, radians, pixels. The table top is the plane z = 0.8 m centred on world (0, 0);
the robot base sits at x = -0.56 m, so +x points away from the robot.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Sequence

import numpy as np

if TYPE_CHECKING:
    from robustbench_sf.tasks.env import SfEnv


@dataclass(frozen=True)
class TaskConfig:
    """Settings shared by every task; tasks subclass it to change defaults or add fields."""

    image_size: int = 128
    """Camera image side (pixels); 128 on CPU, 448 in the paper profile."""
    horizon: int = 300
    """Step cap per episode (control steps at ``control_freq``)."""
    camera: str = "front"
    """Name of the MuJoCo camera that the policy sees."""
    control_freq: int = 20
    """Control steps per second (Hz)."""
    nominal_xy: tuple[float, float] = (0.0, 0.0)
    """Target object's nominal table-plane position (m, world frame)."""
    train_jitter: float = 0.08
    """Half-width (m) of the uniform jitter added per axis to the nominal placement at every reset."""
    workspace: tuple[float, float, float, float] = (-0.17, 0.17, -0.17, 0.17)
    """(x_min, x_max, y_min, y_max) in m: where perturbations may put the target object's centre."""
    displace_step: int = 40
    """Control step at which the mid-rollout displacement moves the target: after the history is
    full, at a re-plan boundary (a multiple of 8), before the expert's first contact with the
    target in any episode, so the jump always changes what the policy has to do."""

    def __post_init__(self) -> None:
        """One-line ValueError for a config that would fail late, per episode (a task plugin's
        ``workspace`` of the wrong shape, a nominal placement outside it, a non-positive horizon)."""
        import math

        ws = self.workspace
        if not (isinstance(ws, (tuple, list)) and len(ws) == 4 and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in ws)
                and ws[0] < ws[1] and ws[2] < ws[3]):
            raise ValueError(f"{type(self).__name__}.workspace must be (x_min, x_max, y_min, y_max) in metres with "
                             f"x_min < x_max and y_min < y_max, got {ws!r}")
        xy = self.nominal_xy
        if not (isinstance(xy, (tuple, list)) and len(xy) == 2 and ws[0] <= xy[0] <= ws[1] and ws[2] <= xy[1] <= ws[3]):
            raise ValueError(f"{type(self).__name__}.nominal_xy {xy!r} must be an (x, y) inside the workspace {ws!r}")
        for name in ("horizon", "image_size", "control_freq"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{type(self).__name__}.{name} must be a positive integer, got {v!r}")


class Expert(ABC):
    """A scripted controller with privileged access to the simulator (for demos and checks only)."""

    def reset(self, env: "SfEnv") -> None:
        """Called once after every env reset."""

    @abstractmethod
    def act(self, env: "SfEnv") -> np.ndarray:
        """Next action (7,): target eef position (m), relative rotation vector (rad), gripper (-1..1)."""


class Task(ABC):
    """One manipulation task. Subclasses set ``name``, ``config_cls`` and ``target_object``."""

    name: ClassVar[str]
    config_cls: ClassVar[type[TaskConfig]] = TaskConfig
    target_object: ClassVar[str]
    """Name of the MuJoCo object the task is about (masks, translation, displacement act on it)."""
    instruction: ClassVar[str] = ""
    """The task in words, as a person would tell the robot ("close the box lid"): every observation
    window carries it (``window["instruction"]``) and the openpi / vla-eval clients send it as the
    prompt. Empty: the first line of the task module's docstring (``api.task_instruction``)."""
    version: ClassVar[int] = 1
    """Bump it whenever what the task does changes outside its config (objects, success test,
    expert, placement code): it is part of every record's condition definition id, so records of
    another task version are never pooled or paired with this one's."""

    def __init__(self, config: TaskConfig | None = None, **overrides: Any):
        base = config or self.config_cls()
        self.config = type(base)(**{**base.__dict__, **overrides}) if overrides else base

    @abstractmethod
    def build_objects(self) -> Sequence:
        """The robosuite MujocoObjects of the scene; one of them is named ``target_object``."""

    def build_markers(self) -> Sequence:
        """Extra visual-only XML bodies for the world (e.g. a target region). Default: none."""
        return ()

    @abstractmethod
    def reset_scene(self, env: "SfEnv", rng: np.random.Generator) -> dict:
        """Place the objects at the nominal placement plus jitter; return what was drawn."""

    @abstractmethod
    def is_success(self, env: "SfEnv") -> bool:
        """Whether the task is solved in the current simulator state."""

    @abstractmethod
    def make_expert(self) -> Expert:
        """A fresh scripted expert for this task."""

    def make_env(self, image_size: int | None = None) -> "SfEnv":
        """Build this task's simulator env (the core reaches envs only through this)."""
        from robustbench_sf.tasks.env import SfEnv

        return SfEnv(self, image_size=image_size)

    def placement_ok(self, env: "SfEnv", xy: np.ndarray) -> bool:
        """Whether the target object may be put at table-plane ``xy`` (m). Default: inside the workspace."""
        x0, x1, y0, y1 = self.config.workspace
        return bool(x0 <= xy[0] <= x1 and y0 <= xy[1] <= y1)


def jittered(nominal: Sequence[float], jitter: float, rng: np.random.Generator) -> np.ndarray:
    """``nominal`` (m) plus uniform noise in [-jitter, jitter] per axis."""
    return np.asarray(nominal, dtype=float) + rng.uniform(-jitter, jitter, size=len(nominal))


def step_toward(current: np.ndarray, goal: np.ndarray, max_step: float) -> np.ndarray:
    """A point on the segment current -> goal at most ``max_step`` (m) from ``current``."""
    delta = np.asarray(goal, dtype=float) - current
    dist = float(np.linalg.norm(delta))
    return np.asarray(goal, dtype=float) if dist <= max_step else current + delta * (max_step / dist)
