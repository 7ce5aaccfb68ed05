"""Batched evaluation: lockstep episodes with one policy call per round.

A batched chunk equals the unbatched one bit for bit (same per-episode noise, fixed row count); a
block's records are the same for any worker count and after a resume that lost part of the block."""
import numpy as np
import pandas as pd
import pytest
import torch
from short_tasks import SHORT_TASK
from test_policies import TRAINABLE, tiny, windows

from robustbench_sf.policies.base import RandomPolicy
from robustbench_sf.rollout.episode import run_episodes
from robustbench_sf.rollout.seeding import EpisodeStreams
from robustbench_sf.run.runner import RunSpec, blocks, plan, run
from robustbench_sf.store.results import ResultsStore

DETERMINISTIC = ["condition", "policy", "checkpoint", "seed", "episode", "success", "steps", "failure", "params",
                 "batch"]


@pytest.mark.parametrize("name", TRAINABLE)
def test_act_batch_equals_act_window_by_window(name):
    policy = tiny(name)
    w = windows(n=3, size=32)
    per = [{k: w[k][i] for k in ("images", "states", "history")} for i in range(3)]
    one = [policy.act(p, np.random.default_rng(i)) for i, p in enumerate(per)]
    many = policy.act_batch(per, [np.random.default_rng(i) for i in range(3)])
    assert policy.batches and len(many) == 3
    for a, b in zip(one, many):
        np.testing.assert_array_equal(a, b)  # same noise, same row count (inference_rows): bit-identical
    assert not np.allclose(many[0], many[1])  # different windows and streams, different chunks


def test_a_policy_that_does_not_batch_is_refused_lockstep(envs):
    s = [EpisodeStreams(42, "pick_cube", "level0", i) for i in range(2)]
    with pytest.raises(ValueError, match="does not batch"):
        run_episodes([envs["pick_cube"]] * 2, RandomPolicy(), s)


def test_blocks_are_fixed_by_episode_index_and_rerun_whole(checkpoint):
    spec = RunSpec(SHORT_TASK, ("level0",), ("fm_dit",), seeds=(42,), episodes=7, profile="test", batch=3,
                   checkpoints={"fm_dit": str(checkpoint)})
    jobs = plan(spec)
    assert [[j.episode for j in b] for b, _ in blocks(spec, jobs, set(range(7)))] == [[0, 1, 2], [3, 4, 5], [6]]
    (block, write), = blocks(spec, jobs, {4})
    assert [j.episode for j in block] == [3, 4, 5] and write == [False, True, False]
    scripted = RunSpec(SHORT_TASK, ("level0",), ("random",), seeds=(42,), episodes=3, profile="test", batch=3)
    assert len(blocks(scripted, plan(scripted), {0, 1, 2})) == 3  # a policy that does not batch: blocks of one


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """An untrained fm_dit (a batching policy) at the test profile's sizes, pinned to the short task."""
    from robustbench_sf.protocol.profiles import get_profile
    from robustbench_sf.registry import POLICIES
    from robustbench_sf.train.checkpoint import save_policy
    cls = POLICIES.get("fm_dit")
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("ckpt") / "fm.safetensors"
    save_policy(cls(**get_profile("test").policy_overrides(cls)), path, train_meta={"task": SHORT_TASK})
    return path


def _frame(results):
    return ResultsStore(results).read().sort_values(["seed", "episode"])[DETERMINISTIC].reset_index(drop=True)


def test_batched_records_are_identical_for_any_worker_count_and_after_a_resume(tmp_path, checkpoint):
    def spec(results):
        return RunSpec(SHORT_TASK, ("level0",), ("fm_dit",), seeds=(42,), episodes=5, profile="test",
                       checkpoints={"fm_dit": str(checkpoint)}, results=str(results), batch=3)

    run(spec(tmp_path / "w1"), workers=1, progress=False, isolate=False)
    run(spec(tmp_path / "w2"), workers=2, progress=False)
    ref = _frame(tmp_path / "w1")
    assert list(ref["batch"]) == [3, 3, 3, 2, 2]  # blocks [0, 1, 2] and [3, 4]
    pd.testing.assert_frame_equal(ref, _frame(tmp_path / "w2"))
    store = ResultsStore(tmp_path / "w1")  # a run killed after part of each block was written
    lost = [p for p in store.files() if p.stem in ("ep00001", "ep00004")]
    assert len(lost) == 2
    for p in lost:
        p.unlink()
    out = run(spec(tmp_path / "w1"), workers=1, progress=False, isolate=False)
    assert out["ran"] == 2 and out["skipped"] == 3
    pd.testing.assert_frame_equal(_frame(tmp_path / "w1"), ref)
