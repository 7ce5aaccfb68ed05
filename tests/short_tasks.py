"""pick_cube cut short, for tests where what an episode does is not the point (faults, signals,
resumes, backends, claims, tables): installed for the suite only, as entry points of the
distribution ``tests/sfbench_test_tasks-0.dist-info`` (found by any process with ``tests/`` on its
path: pytest's, its forked workers, a subprocess or Ray head given ``PYTHONPATH``), so that worker
processes resolve them by name like any task plugin.

- ``pick_cube_short``: 40 control steps (2 s simulated), a fifth of pick_cube's 200; nothing
  lifts the cube in that time, the expert included.
- ``pick_cube_solvable``: 100 steps, where the expert still lifts it (it takes 55-94 steps).
"""
from __future__ import annotations

from dataclasses import dataclass

from robustbench_sf.tasks.pick_cube import PickCube, PickCubeConfig

SHORT_TASK = "pick_cube_short"
SOLVABLE_TASK = "pick_cube_solvable"


@dataclass(frozen=True)
class ShortPickCubeConfig(PickCubeConfig):
    horizon: int = 40


class ShortPickCube(PickCube):
    name = SHORT_TASK
    config_cls = ShortPickCubeConfig


@dataclass(frozen=True)
class SolvablePickCubeConfig(PickCubeConfig):
    horizon: int = 100


class SolvablePickCube(PickCube):
    name = SOLVABLE_TASK
    config_cls = SolvablePickCubeConfig
