import gymnasium
import numpy as np

import robustbench_sf.tasks.gym_env  # noqa: F401  (registers sfbench/* ids)


def test_gym_make_reset_step():
    env = gymnasium.make("sfbench/PushCube-v0", image_size=32)
    a, _ = env.reset(seed=5)
    b, info = env.reset(seed=5)
    np.testing.assert_array_equal(a["image"], b["image"])
    assert "target_mask" in info and "target_mask" not in b
    obs, reward, terminated, truncated, info = env.step(np.concatenate([b["state"][:6], [1.0]]))
    assert obs["image"].shape == (32, 32, 3) and reward == 0.0 and not terminated
    env.close()
    assert {"sfbench/CloseBox-v0", "sfbench/PickCube-v0"} <= set(gymnasium.registry)


def test_a_condition_at_make_time_gives_the_runners_episode():
    from robustbench_sf.policies.base import RandomPolicy
    from robustbench_sf.protocol.conditions import get_condition
    from robustbench_sf.rollout.episode import run_episode
    from robustbench_sf.rollout.seeding import EpisodeStreams
    from robustbench_sf.train.demos import make_task

    env = gymnasium.make("sfbench/PickCube-v0", image_size=32, condition="level2")
    obs, info = env.reset(seed=42, options={"episode": 3})
    sim = make_task("pick_cube", image_size=32).make_env()
    from robustbench_sf.rollout.episode import PerturbedEpisode
    start = PerturbedEpisode(sim, EpisodeStreams(42, "pick_cube", "level2", 3), get_condition("level2").build())
    first = start.start()  # the runner's first observation of that episode (its videos render at 256 px)
    start.end()
    np.testing.assert_array_equal(obs["image"], first["image"])
    rec = run_episode(sim, RandomPolicy(), EpisodeStreams(42, "pick_cube", "level2", 3),
                      get_condition("level2").build())
    assert info["params"]["lighting"] == rec["params"]["lighting"] and info["episode"] == 3
    _, nxt = env.reset()  # no seed: the next episode index of the same seed
    assert nxt["seed"] == 42 and nxt["episode"] == 4 and nxt["params"] != info["params"]
    env.close()


def test_action_bounds_are_the_workspace_and_out_of_bounds_actions_are_clipped_and_counted():
    from robustbench_sf.tasks.gym_env import EEF_HIGH, EEF_LOW
    env = gymnasium.make("sfbench/PickCube-v0", image_size=32)
    assert env.action_space.high[0] <= 0.3 + 1e-6 and env.action_space.low[2] >= 0.8 - 1e-6
    obs, _ = env.reset(seed=0)
    far = np.array([5.0, -5.0, 9.0, 0, 0, 0, 3.0], np.float32)
    _, _, _, _, info = env.step(far)
    assert info["action_clipped"] and info["clipped_steps"] == 1
    _, _, _, _, info = env.step(np.clip(np.concatenate([obs["state"][:6], [1.0]]), EEF_LOW, EEF_HIGH))
    assert not info["action_clipped"] and info["clipped_steps"] == 1
    env.close()


def test_render_honours_render_mode():
    import pytest
    env = gymnasium.make("sfbench/PickCube-v0", image_size=32, render_mode=None)
    env.reset(seed=0)
    assert env.render() is None
    env.close()
    with pytest.raises(ValueError, match="render_mode='human' is not supported"):
        gymnasium.make("sfbench/PickCube-v0", image_size=32, render_mode="human")


VEC = """
import gymnasium, robustbench_sf.tasks.gym_env
{before}
env = gymnasium.make_vec("sfbench/PickCube-v0", num_envs=2, vectorization_mode="async", image_size=32)
obs, _ = env.reset(seed=0)
print("ok", obs["image"].shape)
env.close()
"""


def test_async_vector_env_works_with_defaults_and_fails_fast_after_rendering_in_the_parent():
    import subprocess
    import sys
    ok = subprocess.run([sys.executable, "-c", VEC.format(before="")], capture_output=True, text=True, timeout=180)
    assert ok.returncode == 0 and "ok (2, 32, 32, 3)" in ok.stdout, ok.stderr[-2000:]
    rendered = 'gymnasium.make("sfbench/PickCube-v0", image_size=32).reset(seed=0)'
    bad = subprocess.run([sys.executable, "-c", VEC.format(before=rendered)], capture_output=True, text=True,
                         timeout=60)
    assert bad.returncode != 0 and "context': 'spawn'" in bad.stderr, bad.stderr[-2000:]


def test_gymnasium_check_env_passes_on_every_registered_task():
    from gymnasium.utils.env_checker import check_env

    from robustbench_sf.registry import TASKS
    from robustbench_sf.tasks.gym_env import gym_id
    for name in TASKS.names():
        env = gymnasium.make(gym_id(name), image_size=32)
        check_env(env.unwrapped, skip_render_check=False)
        env.close()
