import numpy as np
import pytest

import robustbench_sf  # noqa: F401  (MUJOCO_GL=egl)
from robustbench_sf.registry import POLICIES, TASKS


def pytest_configure(config):
    """One torch thread per test process: the suite runs several test files at once on two cores,
    and torch's default (one thread per core in every process) oversubscribes them. Evaluation
    workers use one thread whatever this says (``run/block.py``). And the file order below."""
    import torch

    torch.set_num_threads(1)
    if hasattr(config.option, "loadscopereorder"):  # xdist: take files in SLOW_FIRST's order, not by test count
        config.option.loadscopereorder = False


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


SLOW_FIRST = ["test_ray_cluster.py", "test_cli.py", "test_faults.py", "test_runner.py", "test_plugins.py",
              "test_episode.py", "test_remote.py", "test_vla_eval.py", "test_reference.py", "test_slotflow.py",
              "test_pairing.py",
              "test_openpi.py", "test_hostile_inputs.py", "test_gym.py", "test_policies.py", "test_perturbations.py",
              "test_training.py", "test_protocol.py", "test_sequential.py", "test_selftest.py",
              "test_batched_eval.py", "test_determinism.py", "test_data.py", "test_claims.py",
              "test_record_identity.py", "test_packaging.py", "test_sweep.py", "test_replay.py", "test_probe.py",
              "test_export.py", "test_table_layouts.py"]
"""Test files by their measured time (``--durations=0`` summed per file, 15-240 s each, measured at -n 2),
longest first: with ``--dist loadfile`` a long file started last is the suite's tail on one
core. xdist's own reordering (by test count) is turned off in ``pytest_configure`` so that this
order is the one the workers take files in."""


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(SLOW_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(SLOW_FIRST)))  # stable: file order kept otherwise


def untrained_fm_dit(directory, task: str = "pick_cube"):
    """An untrained FM-DiT checkpoint of the test profile's sizes (32 px) saved under ``directory``:
    the served-policy tests' policy (it draws sampling noise, so the episode's stream must cross
    the wire)."""
    import torch

    from robustbench_sf.protocol.profiles import get_profile
    from robustbench_sf.train.checkpoint import save_policy
    cls = POLICIES.get("fm_dit")
    torch.manual_seed(0)
    path = directory / "fm.safetensors"
    save_policy(cls(**get_profile("test").policy_overrides(cls)), path, train_meta={"task": task, "image_size": 32})
    return path
