import numpy as np
import pytest

import robustbench_sf  # noqa: F401  (MUJOCO_GL=egl)
from robustbench_sf.registry import TASKS

TASK_NAMES = ["close_box", "pick_cube", "push_cube"]


@pytest.fixture(scope="session")
def envs():
    """One env per built-in task at 64 px, shared by the whole session (construction costs ~2 s)."""
    made = {name: TASKS.get(name)(image_size=64).make_env() for name in TASK_NAMES}
    yield made
    for env in made.values():
        env.close()


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)
