import numpy as np
import pytest

import robustbench_sf  # noqa: F401  (MUJOCO_GL=egl)
from robustbench_sf.registry import TASKS


def pytest_configure(config):
    """One torch thread per test process: the suite runs several test files at once on two cores,
    and torch's default (one thread per core in every process) oversubscribes them. Evaluation
    workers use one thread whatever this says (``run/block.py``)."""
    import torch

    torch.set_num_threads(1)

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


SLOW_FIRST = ["test_faults.py", "test_cli.py", "test_runner.py", "test_ray_cluster.py", "test_claims.py",
              "test_batched_eval.py", "test_plugins.py", "test_sequential.py", "test_reference.py",
              "test_slotflow.py", "test_protocol.py", "test_determinism.py", "test_remote.py"]
"""Test files that took longest (``--durations``; 20-400 s each on 2 cores), started first: with
``-n 2 --dist loadfile`` a long file started last is the suite's tail on one core."""


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(SLOW_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(SLOW_FIRST)))  # stable: file order kept otherwise
