"""The plugin guide's own code blocks (docs/plugins.md), run as a plugin author would paste them:
the perturbation block and the task block are executed as written, then the task's expert solves
it and the perturbation moves the task's camera and nothing else, with its undo exact."""
import re
import sys
import types
from pathlib import Path

import numpy as np

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "plugins.md"


def guide_module(defines: str) -> types.ModuleType:
    """The guide's Python block that defines ``defines``, executed as a module of its own."""
    blocks = [b for b in re.findall(r"```python\n(.*?)```", GUIDE.read_text(), flags=re.S) if f"class {defines}(" in b]
    assert len(blocks) == 1, f"docs/plugins.md has {len(blocks)} blocks defining {defines}"
    module = types.ModuleType(f"doc_plugin_{defines.lower()}")
    sys.modules[module.__name__] = module  # dataclasses look their module up
    try:
        exec(compile(blocks[0], f"docs/plugins.md ({defines})", "exec"), module.__dict__)
    finally:
        del sys.modules[module.__name__]
    return module


def test_the_guides_task_block_is_a_task_its_expert_solves():
    from robustbench_sf.api import task_instruction
    from robustbench_sf.policies.base import ExpertPolicy
    from robustbench_sf.rollout.episode import run_episode
    from robustbench_sf.rollout.seeding import EpisodeStreams

    task = guide_module("TouchCube").TouchCube(image_size=32)
    env = task.make_env()
    try:
        records = [run_episode(env, ExpertPolicy(), EpisodeStreams(42, task.name, "level0", i)) for i in range(3)]
    finally:
        env.close()
    assert task_instruction(task) == "touch the top of the blue cube"
    assert [r["success"] for r in records] == [True] * 3, records
    assert len({r["scene_fingerprint"] for r in records}) == 3  # the jitter drew three scenes


def test_the_guides_perturbation_block_moves_the_camera_and_nothing_else():
    from robustbench_sf.rollout.episode import PerturbedEpisode
    from robustbench_sf.rollout.seeding import EpisodeStreams

    shift = guide_module("CameraShift").CameraShift(max_offset=0.05)
    shift.validate()
    env = guide_module("TouchCube").TouchCube(image_size=32).make_env()
    try:
        streams = EpisodeStreams(42, "touch_cube", "camera", 0)
        clean = PerturbedEpisode(env, streams, [])
        before = clean.start()
        state = env.sim_state().copy()
        clean.end()
        shifted = PerturbedEpisode(env, streams, [shift])
        moved = shifted.start()
        assert np.array_equal(env.sim_state(), state)  # the scene itself is the same
        assert not np.array_equal(moved["image"], before["image"])  # the view is not
        assert np.array_equal(moved["state"], before["state"])
        assert len(shifted.params["camera_shift"]["model"]["offset"]) == 3
        shifted.end()
        again = PerturbedEpisode(env, streams, [])
        assert np.array_equal(again.start()["image"], before["image"])  # undo restored the camera exactly
        again.end()
    finally:
        env.close()
