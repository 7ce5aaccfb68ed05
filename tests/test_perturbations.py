"""Each perturbation changes what it claims and leaves the rest alone; draws follow the episode key."""
import numpy as np
import pytest
from conftest import TASK_NAMES

from robustbench_sf.perturbations.background import Background
from robustbench_sf.perturbations.displacement import Displacement
from robustbench_sf.perturbations.init_joints import InitJoints, arm_in_contact
from robustbench_sf.perturbations.lighting import Lighting
from robustbench_sf.perturbations.translation import Translation
from robustbench_sf.protocol.conditions import get_condition
from robustbench_sf.rollout.episode import PerturbedEpisode
from robustbench_sf.rollout.seeding import EpisodeStreams


def run_start(env, perturbations, index=0, condition="test", task=None):
    ep = PerturbedEpisode(env, EpisodeStreams(42, task or env.task.name, condition, index), perturbations)
    obs = ep.start(privileged=True)
    state = (env.data.qpos.copy(), env.data.qvel.copy())
    return ep, obs, state


@pytest.mark.parametrize("name", TASK_NAMES)
@pytest.mark.parametrize("plugin", [Background(), Lighting()], ids=["background", "lighting"])
def test_visual_plugins_change_pixels_not_physics(envs, name, plugin):
    env = envs[name]
    _, base, (qpos0, qvel0) = run_start(env, [])
    attributes = set(vars(env))
    ep, pert, (qpos1, qvel1) = run_start(env, [plugin])
    assert set(vars(env)) == attributes, "a perturbation keeps its undo state on itself, not on the env"
    np.testing.assert_array_equal(qpos0, qpos1)
    np.testing.assert_array_equal(qvel0, qvel1)
    outside = ~base["target_mask"]
    diff = np.abs(base["image"].astype(int) - pert["image"].astype(int)).max(axis=-1)
    assert (diff[outside] > 0).mean() > 0.3, "background pixels barely changed"
    if plugin.name == "background":  # the target keeps its look
        assert diff[base["target_mask"]].mean() < 3.0
    ep.end()
    _, restored, _ = run_start(env, [])
    np.testing.assert_array_equal(restored["image"], base["image"])


@pytest.mark.parametrize("name", TASK_NAMES)
def test_translation_moves_target_by_drawn_offset_and_nothing_else(envs, name):
    env = envs[name]
    _, _, (qpos0, _) = run_start(env, [])
    before = env.body_pose(env.task.target_object)
    ep, _, (qpos1, _) = run_start(env, [Translation()])
    after = env.body_pose(env.task.target_object)
    drawn = ep.params["translation"]["reset"]
    np.testing.assert_allclose(after[:2] - before[:2], drawn["offset"], atol=1e-9)
    assert after[2] == pytest.approx(before[2]) and np.all(np.abs(drawn["offset"]) <= 0.15)
    assert env.task.placement_ok(env, after[:2])
    arm = env._arm_qpos
    np.testing.assert_array_equal(qpos0[arm], qpos1[arm])


def test_init_joints_within_limits_collision_free_objects_untouched(envs):
    env = envs["pick_cube"]
    _, base, (qpos0, _) = run_start(env, [])
    home = env.arm_qpos()
    ep, pert, _ = run_start(env, [InitJoints()])
    q = env.arm_qpos()
    lim = env.arm_joint_limits()
    assert np.all(q >= lim[:, 0]) and np.all(q <= lim[:, 1])
    assert np.abs(q - home).max() > 0.01
    np.testing.assert_allclose(q, ep.params["init_joints"]["reset"]["qpos"])
    assert not arm_in_contact(env)
    np.testing.assert_array_equal(base["object_poses"], pert["object_poses"])


@pytest.mark.parametrize("name", TASK_NAMES)
def test_displacement_moves_target_once_at_trigger(envs, name):
    env = envs[name]
    plugin = Displacement(distance=0.10, trigger_step=3)
    ep, _, _ = run_start(env, [plugin])
    target = env.task.target_object
    for t in range(3):
        before = env.body_pose(target)
        assert not ep.before_step(t)
        np.testing.assert_array_equal(env.body_pose(target), before)
    before = env.body_pose(target)
    assert ep.before_step(3)
    after = env.body_pose(target)
    assert np.linalg.norm(after[:2] - before[:2]) == pytest.approx(0.10, abs=1e-9)
    assert after[2] == pytest.approx(before[2])
    np.testing.assert_allclose(after[:2] - before[:2], ep.params["displacement"]["steps"][0]["offset"])
    assert not ep.before_step(4)


@pytest.mark.parametrize("name", TASK_NAMES)
def test_displacement_fires_before_the_decisive_contact_so_the_expert_must_replan(envs, name):
    """At the task's own trigger step the expert has not touched the target yet, and on the same
    scenes the displaced episodes take the expert longer (it re-plans): a jump after the decisive
    contact (close_box's lid at step 40 used to be) would change nothing."""
    from robustbench_sf.train.demos import expert_episode

    env = envs[name]
    cond = get_condition("displace_10cm")
    steps = []
    for i in range(3):
        plain = expert_episode(env, EpisodeStreams(42, name, "displace_10cm", i))
        moved = expert_episode(env, EpisodeStreams(42, name, "displace_10cm", i), cond.build())
        assert plain.success and moved.success
        assert moved.params["displacement"]["steps"][0]["step"] == env.task.config.displace_step
        assert moved.steps != plain.steps, i  # the jump changed the episode
        steps.append((plain.steps, moved.steps))
    assert sum(m for _, m in steps) > sum(p for p, _ in steps) + 10, steps


def test_same_key_same_scene_bit_for_bit_other_index_other_draw(envs):
    env = envs["close_box"]
    perts = get_condition("level3").build() + [Translation()]
    ep_a, a, _ = run_start(env, perts, index=5)
    ep_a.end()
    ep_b, b, _ = run_start(env, perts, index=5)
    ep_b.end()
    ep_c, c, _ = run_start(env, perts, index=6)
    ep_c.end()
    np.testing.assert_array_equal(a["image"], b["image"])
    np.testing.assert_array_equal(a["state"], b["state"])
    assert ep_a.params == ep_b.params
    assert ep_a.params["background"] != ep_c.params["background"]
    assert ep_a.params["translation"] != ep_c.params["translation"]


@pytest.mark.parametrize("name", TASK_NAMES)
def test_camera_moves_the_view_not_the_scene_and_is_undone(envs, name):
    from robustbench_sf.perturbations.camera import Camera
    env = envs[name]
    _, base, (qpos0, qvel0) = run_start(env, [])
    ep, moved, (qpos1, qvel1) = run_start(env, [Camera(max_shift=0.05)])
    np.testing.assert_array_equal(qpos0, qpos1)
    np.testing.assert_array_equal(qvel0, qvel1)
    drawn = ep.params["camera"]["model"]
    assert np.all(np.abs(drawn["shift"]) <= 0.05) and 0 <= drawn["turn"] <= 0.05
    assert not np.array_equal(moved["image"], base["image"])
    ep.end()
    _, restored, _ = run_start(env, [])
    np.testing.assert_array_equal(restored["image"], base["image"])
    ep, same, _ = run_start(env, [Camera(max_shift=0.0)])  # dose 0: the nominal camera, bit for bit
    np.testing.assert_array_equal(same["image"], base["image"])
    ep.end()


@pytest.mark.parametrize("name", TASK_NAMES)
def test_appearance_recolours_only_the_target_and_is_undone(envs, name):
    """Only the target's pixels change (its segmentation mask covers every changed pixel), the
    scene's state does not, and dose 0 and the undo give the nominal image bit for bit."""
    from robustbench_sf.perturbations.appearance import Appearance
    env = envs[name]
    _, base, (qpos0, qvel0) = run_start(env, [])
    ep, moved, (qpos1, qvel1) = run_start(env, [Appearance(strength=1.0)])
    np.testing.assert_array_equal(qpos0, qpos1)
    np.testing.assert_array_equal(qvel0, qvel1)
    changed = np.any(moved["image"] != base["image"], axis=-1)
    assert changed.sum() > 0 and np.all(np.asarray(ep.params["appearance"]["model"]["colour"]) <= 1.0)
    mask = base["target_mask"]
    grown = mask | np.roll(mask, 1, 0) | np.roll(mask, -1, 0) | np.roll(mask, 1, 1) | np.roll(mask, -1, 1)
    assert not np.any(changed & ~grown)  # (one pixel of antialiasing at the silhouette's edge)
    ep.end()
    _, restored, _ = run_start(env, [])
    np.testing.assert_array_equal(restored["image"], base["image"])
    ep, same, _ = run_start(env, [Appearance(strength=0.0)])
    np.testing.assert_array_equal(same["image"], base["image"])
    ep.end()


@pytest.mark.parametrize("name", TASK_NAMES)
def test_table_height_moves_the_table_with_its_objects_not_the_arm(envs, name):
    """Every object starts ``dz`` higher (the table and markers too), the arm where it was; the
    next episode (or dose 0) is the built scene again, bit for bit."""
    from robustbench_sf.perturbations.table_height import TableHeight
    env = envs[name]
    target = env.task.target_object
    _, base, (qpos0, _) = run_start(env, [])
    pose0, table0 = env.body_pose(target), env.model.body("table").pos.copy()
    ep, moved, (qpos1, _) = run_start(env, [TableHeight(max_shift=0.08)])
    dz = ep.params["table_height"]["model"]["dz"]
    assert 0.0 < abs(dz) <= 0.08
    np.testing.assert_array_equal(qpos0[env._arm_qpos], qpos1[env._arm_qpos])
    np.testing.assert_allclose(env.body_pose(target)[:3], pose0[:3] + [0.0, 0.0, dz], atol=1e-9)
    np.testing.assert_allclose(env.model.body("table").pos, table0 + [0.0, 0.0, dz], atol=1e-12)
    assert env.table_top_z() == pytest.approx(0.8 + dz)
    assert not np.array_equal(moved["image"], base["image"])
    ep.end()
    _, restored, (qpos2, _) = run_start(env, [])
    np.testing.assert_array_equal(restored["image"], base["image"])
    np.testing.assert_array_equal(qpos2, qpos0)
    ep, same, (qpos3, _) = run_start(env, [TableHeight(max_shift=0.0)])
    np.testing.assert_array_equal(same["image"], base["image"])
    np.testing.assert_array_equal(qpos3, qpos0)
    ep.end()


@pytest.mark.parametrize("name", TASK_NAMES)
def test_distractors_draw_objects_clear_of_the_task_and_change_only_pixels(envs, name):
    """Pixels change away from the target (its mask is the same), the simulation does not; every
    distractor keeps its clearance from the task's objects; dose 0 and the undo give level 0's image."""
    from robustbench_sf.perturbations.distractors import Distractors
    env = envs[name]
    _, base, (qpos0, qvel0) = run_start(env, [])
    plugin = Distractors(count=4)
    ep, moved, (qpos1, qvel1) = run_start(env, [plugin])
    np.testing.assert_array_equal(qpos0, qpos1)
    np.testing.assert_array_equal(qvel0, qvel1)
    np.testing.assert_array_equal(moved["target_mask"], base["target_mask"])
    drawn = ep.params["distractors"]["reset"]
    assert drawn["placed"] == len(drawn["distractors"]) >= 3
    for d in drawn["distractors"]:
        for obj in env._objects:
            assert np.linalg.norm(np.asarray(d["xy"]) - env.body_pose(obj)[:2]) >= plugin.clearance
    assert np.any(moved["image"] != base["image"])
    ep.end()
    _, restored, _ = run_start(env, [])
    np.testing.assert_array_equal(restored["image"], base["image"])
    ep, same, _ = run_start(env, [Distractors(count=0)])
    np.testing.assert_array_equal(same["image"], base["image"])
    ep.end()


def test_dynamics_scales_from_the_stored_model_never_compounding(envs):
    from robustbench_sf.perturbations.dynamics import Dynamics
    env = envs["push_cube"]
    m = env.model
    stored = (m.geom_friction.copy(), m.body_mass.copy(), m.body_inertia.copy(), m.dof_damping.copy())
    _, _, (qpos0, _) = run_start(env, [])
    plugin = Dynamics(spread=1.0)
    bodies, geoms, dofs = plugin._ids(env)
    for index in range(3):  # three episodes in a row on one env: each scaled from the stored values
        ep, _, (qpos1, _) = run_start(env, [plugin], index=index)
        f = ep.params["dynamics"]["model"]
        assert all(0.5 <= f[k] <= 2.0 for k in ("friction", "mass", "damping"))
        np.testing.assert_allclose(m.geom_friction[geoms, 0], stored[0][geoms, 0] * f["friction"], rtol=1e-12)
        np.testing.assert_allclose(m.body_mass[bodies], stored[1][bodies] * f["mass"], rtol=1e-12)
        np.testing.assert_allclose(m.dof_damping[dofs], stored[3][dofs] * f["damping"], rtol=1e-12)
        others = np.setdiff1d(np.arange(m.nbody), bodies)
        np.testing.assert_array_equal(m.body_mass[others], stored[1][others])
        if index == 0:
            np.testing.assert_array_equal(qpos0[env._arm_qpos], qpos1[env._arm_qpos])  # the start is untouched
        ep.end()
        for now, then in zip((m.geom_friction, m.body_mass, m.body_inertia, m.dof_damping), stored):
            np.testing.assert_array_equal(now, then)
