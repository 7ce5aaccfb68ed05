"""A record is a function of its key: the same episode keys give identical records (trajectory
digest included) at --batch 1 and --batch 10, beside other episodes, and after neighbours ended
early; a policy's noise and a perturbation's draws do not depend on the condition (common random
numbers)."""
import numpy as np
import pandas as pd
import pytest
from short_tasks import SHORT_TASK
from test_data import synthetic_episode

from robustbench_sf.rollout.episode import run_episode, run_episodes
from robustbench_sf.rollout.seeding import EpisodeStreams
from robustbench_sf.run.runner import RunSpec, run
from robustbench_sf.store.results import ResultsStore
from robustbench_sf.train.checkpoint import load_policy
from robustbench_sf.train.data import write_dataset
from robustbench_sf.train.demos import make_task
from robustbench_sf.train.training import train_policy

SAME = ["policy", "checkpoint", "seed", "episode", "success", "success_end", "steps", "failure", "params",
        "scene_fingerprint", "actions_digest"]


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory):
    """A synthetic dataset of the short task at 32 px (what a policy learns here is not the point)."""
    path = tmp_path_factory.mktemp("demos") / "short_test"
    episodes = [synthetic_episode(60, size=32, seed=s) for s in range(5)]
    write_dataset(path, episodes, {"task": SHORT_TASK, "image_size": 32})
    return path


@pytest.fixture(scope="module")
def trained(demo_dir, tmp_path_factory):
    """A2A trained for one epoch at the test profile: the policy whose batched arithmetic differed
    by batch size before fixed-row inference (batch 1, 2-15 and 16 rows gave three answers)."""
    out = tmp_path_factory.mktemp("det") / "a2a.safetensors"
    return train_policy("a2a", SHORT_TASK, "test", epochs=1, out=out, data=demo_dir, progress=False)


def _records(results, condition="level0"):
    frame = ResultsStore(results).read(condition=condition)
    return frame.sort_values(["seed", "episode"])[SAME].reset_index(drop=True)


def test_records_are_identical_at_batch_1_and_10_over_whole_episodes(trained, tmp_path):
    def spec(batch, results):
        return RunSpec(SHORT_TASK, ("level0",), ("a2a",), seeds=(42,), episodes=4, profile="test", batch=batch,
                       checkpoints={"a2a": str(trained)}, results=str(results))

    run(spec(1, tmp_path / "b1"), workers=1, progress=False, isolate=False)
    run(spec(10, tmp_path / "b10"), workers=1, progress=False, isolate=False)
    one, ten = _records(tmp_path / "b1"), _records(tmp_path / "b10")
    assert (one["steps"] == make_task(SHORT_TASK).config.horizon).all(), "whole episodes, to the task's horizon"
    pd.testing.assert_frame_equal(one, ten)
    assert one["actions_digest"].nunique() == len(one)  # four different trajectories, each reproduced


def test_a_chunk_does_not_depend_on_its_neighbours_or_on_neighbours_that_ended(trained):
    policy = load_policy(trained)
    task = make_task(SHORT_TASK, image_size=32)
    envs = [task.make_env() for _ in range(3)]
    short = make_task(SHORT_TASK, image_size=32, horizon=15).make_env()  # a neighbour that ends early
    key = EpisodeStreams(42, SHORT_TASK, "level0", 7)
    alone = run_episode(envs[0], policy, key)
    others = [EpisodeStreams(43, SHORT_TASK, "level0", 1), EpisodeStreams(44, SHORT_TASK, "level0", 3)]
    beside = run_episodes(envs, policy, [key, *others])
    after_end = run_episodes([short, envs[0]], policy, [EpisodeStreams(42, SHORT_TASK, "level0", 2), key])
    assert after_end[0]["steps"] == 15 and alone["steps"] == task.config.horizon
    for rec in (beside[0], after_end[1]):
        assert {k: rec[k] for k in ("steps", "success", "actions_digest", "scene_fingerprint")} == \
               {k: alone[k] for k in ("steps", "success", "actions_digest", "scene_fingerprint")}
    for env in envs + [short]:
        env.close()


def test_policy_noise_and_perturbation_draws_do_not_depend_on_the_condition():
    a, b = EpisodeStreams(42, "push_cube", "level0", 3), EpisodeStreams(42, "push_cube", "level2", 3)
    assert a.policy().integers(2**62) == b.policy().integers(2**62)
    assert a.perturbation("lighting").random() == b.perturbation("lighting").random()
    assert a.policy().integers(2**62) != EpisodeStreams(42, "push_cube", "level0", 4).policy().integers(2**62)
    assert a.perturbation("lighting").random() != a.perturbation("background").random()


def test_a_blind_policy_scores_the_same_under_a_visual_only_condition_episode_by_episode(demo_dir, tmp_path):
    blind = train_policy("a2a_blind", SHORT_TASK, "test", epochs=1, out=tmp_path / "blind.safetensors",
                         data=demo_dir, progress=False)
    visual = ("level2", "camera_10cm", "noise_8", "appearance_100", "distractors_4",
              "blur_2px_jpeg_20")  # the paper's and the new visual axes
    spec = RunSpec(SHORT_TASK, ("level0", *visual), ("a2a_blind",), seeds=(42,), episodes=2, profile="test",
                   batch=10, checkpoints={"a2a_blind": str(blind)}, results=str(tmp_path / "r"))
    run(spec, workers=1, progress=False, isolate=False)
    level0 = _records(tmp_path / "r", "level0")
    cols = ["seed", "episode", "success", "steps", "actions_digest"]
    for condition in visual:
        other = _records(tmp_path / "r", condition)
        pd.testing.assert_frame_equal(level0[cols], other[cols], obj=condition)
    level2 = _records(tmp_path / "r", "level2")
    assert not np.array_equal(level0["params"], level2["params"])  # level2 did draw its lighting/background
