"""Policy contract tests: every trainable policy overfits, round-trips, and acts deterministically."""
import numpy as np
import pytest
import torch

from robustbench_sf.errors import SfbenchError
from robustbench_sf.policies.nn.normalizer import MinMaxNormalizer
from robustbench_sf.registry import POLICIES
from robustbench_sf.train.checkpoint import load_policy, save_policy

TRAINABLE = ["a2a", "vita", "fm_dit", "ddpm_dit", "score_unet", "slotflow"]
TINY = {"feat_dim": 16, "cond_dim": 64, "latent_dim": 64, "dit_dim": 64, "dit_depth": 2, "unet_dims": (32, 64),
        "slot_dim": 32, "cfm_width": 32, "decoder_hidden": 16}


def tiny(name, **extra):
    cls = POLICIES.get(name)
    fields = set(cls.config_cls.__dataclass_fields__)
    torch.manual_seed(0)
    return cls(**{k: v for k, v in {**TINY, **extra}.items() if k in fields})


def windows(n=4, size=16, seed=0):
    r = np.random.default_rng(seed)
    t = np.linspace(0, 1, 8, dtype=np.float32)
    future = np.stack([np.stack([np.sin(t * (i + 1))] * 7, axis=1) * 0.8 for i in range(n)]).astype(np.float32)
    return {"images": r.integers(0, 256, (n, 2, size, size, 3), dtype=np.uint8),
            "states": r.uniform(-1, 1, (n, 2, 7)).astype(np.float32),
            "history": r.uniform(-1, 1, (n, 8, 7)).astype(np.float32), "future": future}


def sample_error(policy, batch) -> float:
    policy.model.eval()
    with torch.no_grad():
        out = policy.model.sample(batch, torch.Generator().manual_seed(0))
    policy.model.train()
    return float(((out - batch["future"]) ** 2).mean())


@pytest.mark.parametrize("name", TRAINABLE)
def test_overfits_a_handful_of_windows(name):
    """Sampled chunks approach the training targets: squared error falls by at least 10x within
    400 optimiser steps (1200 for DDPM), looked at every 50 (most policies get there by the first)."""
    policy = tiny(name)
    batch = policy.to_batch(windows())
    before = sample_error(policy, batch)
    model = policy.model.train()
    opt = torch.optim.Adam(model.parameters(), lr=2e-3)
    torch.manual_seed(1)
    after = before
    for step in range(1, (1200 if name == "ddpm_dit" else 400) + 1):  # epsilon-prediction DDPM converges slowest
        loss, _ = model.loss(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step % 50 == 0:
            after = sample_error(policy, batch)
            if after < before / 10:
                break
    assert after < before / 10, (before, after)


@pytest.mark.parametrize("name", TRAINABLE)
def test_checkpoint_round_trip_gives_identical_actions(name, tmp_path):
    policy = tiny(name)
    policy.action_norm = MinMaxNormalizer(-2 * np.ones(7), 3 * np.ones(7))
    w = {k: v[0] for k, v in windows().items() if k != "future"}
    a = policy.act(w, np.random.default_rng(5))
    path = save_policy(policy, tmp_path / f"{name}.safetensors")
    back = load_policy(path, expect=name)
    b = back.act(w, np.random.default_rng(5))
    np.testing.assert_array_equal(a, b)
    assert a.shape == (8, 7) and np.isfinite(a).all()
    c = back.act(w, np.random.default_rng(6))
    if name not in ("a2a", "vita", "slotflow"):  # the flow from history / vision is deterministic
        assert not np.array_equal(a, c)


def test_a2a_start_modes_differ_and_are_validated():
    w = {k: v[0] for k, v in windows().items() if k != "future"}
    outs = {m: tiny("a2a", start_mode=m).act(w, np.random.default_rng(0))
            for m in ("history", "gaussian", "zero", "shuffle")}
    assert not np.array_equal(outs["history"], outs["gaussian"])
    assert not np.array_equal(outs["history"], outs["zero"])
    with pytest.raises(ValueError, match="start_mode"):
        tiny("a2a", start_mode="bogus")


def test_loading_errors_are_clear(tmp_path):
    path = save_policy(tiny("fm_dit"), tmp_path / "fm.safetensors")
    with pytest.raises(SfbenchError, match="holds a 'fm_dit' policy, not 'a2a'"):
        load_policy(path, expect="a2a")
    truncated = tmp_path / "cut.safetensors"
    truncated.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(SfbenchError, match="not a readable safetensors"):
        load_policy(truncated)
    with pytest.raises(SfbenchError, match="no checkpoint"):
        load_policy(tmp_path / "absent.safetensors")
    # same policy, different width: a shape mismatch names the tensor
    wide = tiny("fm_dit", dit_dim=128)
    import json

    from safetensors.torch import save_file

    from robustbench_sf.train.checkpoint import read_meta
    meta = read_meta(path)
    save_file(wide.model.state_dict(), str(tmp_path / "bad.safetensors"), metadata={"sfbench": json.dumps(meta)})
    with pytest.raises(SfbenchError, match="has shape"):
        load_policy(tmp_path / "bad.safetensors")


def test_delta_actions_accumulate_from_the_observed_pose_and_keep_the_server_url_clean():
    from scipy.spatial.transform import Rotation

    from robustbench_sf.api import EEF_NOMINAL_FRAME
    from robustbench_sf.policies.websocket_policy import delta_to_absolute, split_address

    assert split_address("ws://h:1?actions=delta&token=x") == ("ws://h:1?token=x", "delta")
    assert split_address("ws://h:1") == ("ws://h:1", "absolute")
    state = np.array([0.1, -0.2, 0.9, 0.05, -0.1, 0.2, 0.04], np.float32)
    hold = delta_to_absolute(np.zeros((1, 7)), state)
    np.testing.assert_allclose(hold[0, :6], state[:6], atol=1e-6)  # a zero delta holds the observed pose
    turn = 0.3
    chunk = np.zeros((2, 7))
    chunk[:, 0], chunk[:, 5], chunk[:, 6] = 0.01, turn, [-1.0, 1.0]  # +1 cm x and +0.3 rad about world z, twice
    out = delta_to_absolute(chunk, state)
    np.testing.assert_allclose(out[:, 0], [0.11, 0.12], atol=1e-6)
    np.testing.assert_allclose(out[:, 1:3], np.tile(state[1:3], (2, 1)), atol=1e-6)
    assert list(out[:, 6]) == [-1.0, 1.0]  # the gripper command as the server gave it
    world = lambda rotvec: EEF_NOMINAL_FRAME @ Rotation.from_rotvec(rotvec).as_matrix()  # noqa: E731
    want = Rotation.from_rotvec([0, 0, 2 * turn]).as_matrix() @ world(state[3:6])
    np.testing.assert_allclose(world(out[1, 3:6]), want, atol=1e-5)
