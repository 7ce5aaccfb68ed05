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
