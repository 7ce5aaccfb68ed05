"""Task contract tests, parametrised over every built-in task."""
import numpy as np
import pytest
from conftest import TASK_NAMES, rng

from robustbench_sf.tasks.scene import TABLE_TOP_Z


@pytest.mark.parametrize("name", TASK_NAMES)
def test_reset_is_deterministic_for_a_seed(envs, name):
    env = envs[name]
    a = env.reset(rng(7))
    env.step(np.concatenate([env.eef_pos() + 0.05, np.zeros(3), [1.0]]))  # disturb between resets
    b = env.reset(rng(7))
    c = env.reset(rng(8))
    np.testing.assert_array_equal(a["image"], b["image"])
    np.testing.assert_array_equal(a["state"], b["state"])
    np.testing.assert_array_equal(a["object_poses"], b["object_poses"])
    assert not np.array_equal(a["object_poses"], c["object_poses"])


@pytest.mark.parametrize("name", TASK_NAMES)
def test_observation_contract(envs, name):
    env = envs[name]
    obs = env.reset(rng(0))
    assert obs["image"].shape == (64, 64, 3) and obs["image"].dtype == np.uint8
    assert obs["state"].shape == (7,) and obs["state"].dtype == np.float32
    assert obs["target_mask"].shape == (64, 64) and obs["target_mask"].dtype == bool
    assert set(env.observe(privileged=False)) == {"image", "state"}
    # upright: the table (bright, bottom rows) is below the wall (top rows)
    assert obs["image"][-4:].mean() > obs["image"][:4].mean()


@pytest.mark.parametrize("name", TASK_NAMES)
def test_mask_marks_target_pixels_and_only_those(envs, name):
    env = envs[name]
    obs = env.reset(rng(1))
    target = env.task.target_object
    pose = env.body_pose(target)
    env.set_object_pose(target, pose[:3] + [0.0, 3.0, -5.0], pose[3:])  # out of sight
    gone = env.observe()
    changed = np.any(obs["image"] != gone["image"], axis=-1)
    mask = obs["target_mask"]
    assert mask.sum() > 8
    assert not np.any(changed & ~mask), "pixels outside the mask changed when the target left"
    assert (mask & ~changed).sum() <= 0.02 * mask.sum(), "mask covers pixels the target does not"
    assert not gone["target_mask"].any()


@pytest.mark.parametrize("name", TASK_NAMES)
def test_not_solved_at_reset_and_expert_solves_it(envs, name):
    env = envs[name]
    env.reset(rng(3))
    assert not env.is_success()
    expert = env.task.make_expert()
    expert.reset(env)
    for _ in range(env.config.horizon):
        env.apply(expert.act(env))
        if env.is_success():
            break
    assert env.is_success()


def test_close_box_success_is_the_lid_angle(envs):
    env = envs["close_box"]
    env.reset(rng(0))
    assert not env.is_success()
    env.set_joint_qpos(env.task.hinge_joint, 0.5 * env.task.config.success_angle)
    assert env.is_success()
    env.set_joint_qpos(env.task.hinge_joint, 2.0 * env.task.config.success_angle)
    assert not env.is_success()


def test_pick_cube_success_is_height(envs):
    env = envs["pick_cube"]
    env.reset(rng(0))
    pose = env.body_pose("cube")
    env.set_object_pose("cube", pose[:3] + [0, 0, env.task.config.lift_height + 0.01], pose[3:])
    assert env.is_success()
    env.set_object_pose("cube", pose[:3] + [0, 0, env.task.config.lift_height - 0.01], pose[3:])
    assert not env.is_success()


def test_push_cube_success_is_distance_to_target(envs):
    env = envs["push_cube"]
    env.reset(rng(0))
    tx, ty = env.task.config.target_xy
    r = env.task.config.success_radius
    env.set_object_pose("cube", np.array([tx + 0.8 * r, ty, TABLE_TOP_Z + 0.02]))
    assert env.is_success()
    env.set_object_pose("cube", np.array([tx + 1.2 * r, ty, TABLE_TOP_Z + 0.02]))
    assert not env.is_success()
    assert not env.task.placement_ok(env, np.array([tx, ty]))
