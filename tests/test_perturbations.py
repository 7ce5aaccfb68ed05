import numpy as np
import pytest

from conftest import TASK_NAMES
from perturbations.init_joints import InitJoints, arm_in_contact
from perturbations.translation import Translation
from robustbench_sf.seeding import episode_rng


@pytest.mark.parametrize("name", TASK_NAMES)
def test_translation_moves_target_by_drawn_offset_and_nothing_else(envs, name):
    env = envs[name]
    rng = episode_rng(42, name, "pos", 0)
    env.reset(rng)
    before = env.body_pose(env.task.target_object)
    q_before = env.arm_qpos()
    drawn = Translation().on_reset(env, rng)
    after = env.body_pose(env.task.target_object)
    np.testing.assert_allclose(after[:2] - before[:2], drawn["offset"], atol=1e-9)
    assert after[2] == pytest.approx(before[2])
    assert np.all(np.abs(drawn["offset"]) <= 0.15)
    assert env.task.placement_ok(env, after[:2])
    np.testing.assert_array_equal(env.arm_qpos(), q_before)


def test_init_joints_within_limits_and_collision_free(envs):
    env = envs["pick_cube"]
    rng = episode_rng(42, "pick_cube", "level3", 0)
    env.reset(rng)
    home = env.arm_qpos()
    drawn = InitJoints().on_reset(env, rng)
    q = env.arm_qpos()
    lim = env.arm_joint_limits()
    assert np.all(q >= lim[:, 0]) and np.all(q <= lim[:, 1])
    assert np.abs(q - home).max() > 0.01
    np.testing.assert_allclose(q, drawn["qpos"])
    assert not arm_in_contact(env)


def test_same_key_same_draw_other_index_other_draw(envs):
    env = envs["pick_cube"]

    def draw(index):
        rng = episode_rng(42, "pick_cube", "pos", index)
        env.reset(rng)
        return Translation().on_reset(env, rng)["offset"]

    assert draw(3) == draw(3)
    assert draw(3) != draw(4)
