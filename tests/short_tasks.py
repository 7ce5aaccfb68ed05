"""pick_cube cut to 40 control steps (2 s of simulated time), for tests where what an episode does
is not the point (faults, signals, resumes, backends, tables): a random-policy episode takes a
fifth of pick_cube's 200 steps. Installed for the suite only, as the entry point
``pick_cube_short`` of the distribution ``tests/sfbench_test_tasks-0.dist-info`` (found by any
process with ``tests/`` on its path: pytest's, its forked workers, a subprocess given
``PYTHONPATH``), so that worker processes resolve it by name like any task plugin."""
from __future__ import annotations

from dataclasses import dataclass

from robustbench_sf.tasks.pick_cube import PickCube, PickCubeConfig

SHORT_TASK = "pick_cube_short"


@dataclass(frozen=True)
class ShortPickCubeConfig(PickCubeConfig):
    horizon: int = 40


class ShortPickCube(PickCube):
    name = SHORT_TASK
    config_cls = ShortPickCubeConfig
