"""The one episode loop: window and history contract, chunked execution, faults stay in their episode."""
import numpy as np
import pytest

from robustbench_sf.perturbations.displacement import Displacement
from robustbench_sf.policies.base import ExpertPolicy, Policy
from robustbench_sf.rollout.episode import run_episode
from robustbench_sf.rollout.seeding import EpisodeStreams


class Spy(Policy):
    """Holds the current pose; records every window it is given."""

    name = "spy"
    n_obs_steps = 2
    horizon = 4
    n_action_steps = 3

    def __init__(self, fault=None):
        self.windows, self.fault = [], fault

    def act(self, window, rng):
        self.windows.append({k: np.array(v) for k, v in window.items()})
        s = window["states"][-1]
        chunk = np.tile(np.concatenate([s[:3] + [0.0, 0.0, 0.001 * len(self.windows)], s[3:6], [-1.0]]), (4, 1))
        if self.fault == "raise" and len(self.windows) == 2:
            raise RuntimeError("boom")
        if self.fault == "shape":
            return chunk[:, :5]
        if self.fault == "nan" and len(self.windows) == 3:
            chunk[0, 0] = np.nan
        return chunk.astype(np.float32)


def streams(i=0, condition="level0", task="pick_cube"):
    return EpisodeStreams(42, task, condition, i)


def test_window_contract_history_and_chunking(envs):
    env = envs["pick_cube"]
    spy = Spy()
    rec = run_episode(env, spy, streams(), [])
    assert rec["steps"] == env.config.horizon and not rec["success"] and rec["failure"] is None
    first, second = spy.windows[0], spy.windows[1]
    assert set(first) == {"images", "states", "history", "instruction"}  # no privileged field reaches a policy
    assert first["instruction"] == "pick up the red cube" == env.task.instruction
    assert first["images"].shape == (2, 64, 64, 3) and first["history"].shape == (8, 7)
    np.testing.assert_array_equal(first["history"][0], np.concatenate([first["states"][-1][:6], [-1.0]]))
    assert len(spy.windows) == -(-env.config.horizon // 3)  # re-plans every n_action_steps = 3
    # the history holds the executed actions: the first 3 rows of the first chunk
    np.testing.assert_allclose(second["history"][-3:, 2], first["states"][-1][2] + 0.001, atol=1e-6)


def test_displacement_leaves_history_stale_and_shows_in_next_window(envs):
    env = envs["pick_cube"]
    spy = Spy()
    run_episode(env, spy, streams(condition="displace_10cm"), [Displacement(distance=0.1, trigger_step=3)])
    # re-plan at t = 3 sees the moved cube in its latest frame but the pre-move history
    before, after = spy.windows[0], spy.windows[1]
    assert not np.array_equal(before["images"][-1], after["images"][-1])
    assert after["history"].shape == (8, 7)


@pytest.mark.parametrize("fault, reason", [("raise", "policy raised RuntimeError: boom"),
                                           ("shape", "bad action shape (4, 5)"), ("nan", "non-finite action")])
def test_faults_end_the_episode_with_a_reason(envs, fault, reason):
    rec = run_episode(envs["pick_cube"], Spy(fault), streams(), [])
    assert rec["failure"].startswith(reason) and not rec["success"]
    rec = run_episode(envs["pick_cube"], Spy(), streams(), [])  # the env still works afterwards
    assert rec["failure"] is None


def test_expert_through_the_episode_loop_succeeds(envs):
    rec = run_episode(envs["close_box"], ExpertPolicy(), streams(task="close_box"), [])
    assert rec["success"] and rec["success_end"] and rec["steps"] < envs["close_box"].config.horizon


def test_same_key_same_record(envs):
    a = run_episode(envs["pick_cube"], Spy(), streams(3), [])
    b = run_episode(envs["pick_cube"], Spy(), streams(3), [])
    assert a["params"] == b["params"] and a["steps"] == b["steps"]


def test_videos_are_rendered_at_a_viewing_size_and_mark_the_mid_rollout_step(envs):
    """--record frames: 256 px whatever the policy's input size (64 px here), the step at which the
    displacement acted framed in red, and the records the same as without recording."""
    env = envs["pick_cube"]
    move = [Displacement(distance=0.1, trigger_step=3)]
    rec = run_episode(env, ExpertPolicy(), streams(condition="displace_10cm"), move, record=True)
    plain = run_episode(env, ExpertPolicy(), streams(condition="displace_10cm"), move)
    frames = rec.pop("frames")
    assert frames[0].shape == (env.VIEW_SIZE, env.VIEW_SIZE, 3) and env.config.image_size != env.VIEW_SIZE
    red = [i for i, f in enumerate(frames) if f[:3, :, 0].mean() > 200 and f[:3, :, 1].mean() < 60]
    assert red == [3]
    timing = ("wall_s", "infer_ms_mean", "infer_ms_p90")
    assert {k: v for k, v in rec.items() if k not in timing} == {k: v for k, v in plain.items() if k not in timing}


def test_an_inference_delay_holds_the_last_action_before_each_chunk(envs):
    """With ``inference_delay(steps=2)``, each chunk's 3 actions run after 2 held steps: the
    policy is asked every 5 steps, and the history shows the held (repeated) actions."""
    from robustbench_sf.perturbations.inference_delay import InferenceDelay
    env = envs["pick_cube"]
    spy = Spy()
    rec = run_episode(env, spy, streams(), [InferenceDelay(steps=2)])
    assert rec["steps"] == env.config.horizon and rec["failure"] is None
    assert len(spy.windows) == -(-env.config.horizon // 5)
    first, second = spy.windows[0], spy.windows[1]
    pad = np.concatenate([first["states"][-1][:6], [-1.0]])
    held = second["history"][-5:]  # 2 held pad actions, then the first chunk's 3
    np.testing.assert_allclose(held[:2], np.tile(pad, (2, 1)), atol=1e-6)
    np.testing.assert_allclose(held[2:, 2], first["states"][-1][2] + 0.001, atol=1e-6)
    third = spy.windows[2]
    np.testing.assert_allclose(third["history"][-5:-3], np.tile(held[-1], (2, 1)), atol=1e-6)  # then the last one
    none = Spy()
    same = run_episode(env, none, streams(), [InferenceDelay(steps=0)])  # dose 0: level 0's episode
    assert same["actions_digest"] == run_episode(env, Spy(), streams(), [])["actions_digest"]


def test_image_corruption_blurs_and_compresses_what_the_policy_sees_not_the_scene(envs):
    """Blur (and JPEG) reach the policy's frames: a blurred frame is smoother (less pixel-to-pixel
    variation), the simulation and states are untouched, the corruption is the same on a rerun,
    and dose 0 is level 0."""
    from robustbench_sf.perturbations.image_corruption import ImageCorruption
    env = envs["pick_cube"]
    clean, blurred, jpeg, none = Spy(), Spy(), Spy(), Spy()
    a = run_episode(env, clean, streams(), [])
    b = run_episode(env, blurred, streams(), [ImageCorruption(blur_px=2.0)])
    c = run_episode(env, jpeg, streams(), [ImageCorruption(blur_px=0.0, jpeg_quality=20)])
    d = run_episode(env, none, streams(), [ImageCorruption(blur_px=0.0)])
    assert a["actions_digest"] == b["actions_digest"] == c["actions_digest"] == d["actions_digest"]

    def roughness(spy):  # mean absolute difference of horizontally adjacent pixels
        frames = np.stack([w["images"][-1] for w in spy.windows]).astype(float)
        return np.abs(np.diff(frames, axis=2)).mean()
    assert roughness(blurred) < 0.7 * roughness(clean)
    for w0, w1, w2, w3 in zip(clean.windows, blurred.windows, jpeg.windows, none.windows):
        np.testing.assert_array_equal(w0["states"], w1["states"])
        np.testing.assert_array_equal(w0["images"], w3["images"])
        assert not np.array_equal(w0["images"], w2["images"])
    again = Spy()
    run_episode(env, again, streams(), [ImageCorruption(blur_px=2.0)])
    assert all(np.array_equal(u["images"], v["images"]) for u, v in zip(blurred.windows, again.windows))


def test_sensor_noise_changes_what_the_policy_sees_not_the_scene(envs):
    """Pixel noise reaches the policy's windows with the declared std; the simulation (hence the
    states and, for a state-driven policy, the actions) is untouched; dose 0 is level 0."""
    from robustbench_sf.perturbations.sensor_noise import SensorNoise
    env = envs["pick_cube"]
    clean, noisy, none = Spy(), Spy(), Spy()
    a = run_episode(env, clean, streams(), [])
    b = run_episode(env, noisy, streams(), [SensorNoise(pixel_std=8.0)])
    c = run_episode(env, none, streams(), [SensorNoise(pixel_std=0.0)])
    assert a["actions_digest"] == b["actions_digest"] == c["actions_digest"]
    for w0, w1, w2 in zip(clean.windows, noisy.windows, none.windows):
        np.testing.assert_array_equal(w0["states"], w1["states"])
        np.testing.assert_array_equal(w0["images"], w2["images"])
    x = np.stack([w["images"][-1] for w in clean.windows]).astype(float)
    y = np.stack([w["images"][-1] for w in noisy.windows]).astype(float)
    inside = (x > 40) & (x < 215)  # away from the clip at 0 and 255
    assert abs((y - x)[inside].std() / 8.0 - 1) < 0.1 and abs((y - x)[inside].mean()) < 0.5
    again = Spy()
    run_episode(env, again, streams(), [SensorNoise(pixel_std=8.0)])
    assert all(np.array_equal(u["images"], v["images"]) for u, v in zip(noisy.windows, again.windows))
