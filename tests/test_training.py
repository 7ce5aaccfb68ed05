"""The shared training loop: it learns, writes what it claims, and a killed run resumes exactly."""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from safetensors.torch import load_file
from test_data import synthetic_episode

from robustbench_sf.train.checkpoint import load_policy, read_meta
from robustbench_sf.train.data import write_dataset
from robustbench_sf.train.training import plot_losses, train_policy


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory):
    path = tmp_path_factory.mktemp("demos") / "pick_cube_test"
    eps = [synthetic_episode(60, size=32, seed=s) for s in range(5)]
    write_dataset(path, eps, {"task": "pick_cube", "image_size": 32})
    return path


def test_training_writes_checkpoint_log_and_plot(demo_dir, tmp_path):
    out = train_policy("fm_dit", "pick_cube", "test", epochs=3, out=tmp_path / "fm.safetensors", data=demo_dir,
                       progress=False)
    meta = read_meta(out)
    assert meta["policy"] == "fm_dit" and meta["train"]["epochs"] == 3 and len(meta["train"]["dataset_hash"]) == 16
    rows = [json.loads(x) for x in (tmp_path / "fm.log.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in rows] == [0, 1, 2]
    assert rows[-1]["loss"] < rows[0]["loss"]
    policy = load_policy(out)
    np.testing.assert_allclose(policy.action_norm.low, np.min(np.concatenate(
        [synthetic_episode(60, 32, s).actions for s in range(5)]), axis=0), rtol=1e-6)
    png = plot_losses(tmp_path / "fm.log.jsonl", tmp_path / "loss.png")
    assert png.stat().st_size > 1000


def test_wrong_task_dataset_is_refused(demo_dir, tmp_path):
    from robustbench_sf.errors import SfbenchError
    with pytest.raises(SfbenchError, match="holds pick_cube demos, not push_cube"):
        train_policy("fm_dit", "push_cube", "test", epochs=1, out=tmp_path / "x.safetensors", data=demo_dir,
                     progress=False)


def test_sigkilled_training_resumes_to_the_uninterrupted_result(demo_dir, tmp_path):
    epochs = 4
    ref = train_policy("a2a", "pick_cube", "test", epochs=epochs, out=tmp_path / "ref.safetensors", data=demo_dir,
                       progress=False)
    out = tmp_path / "killed.safetensors"
    cmd = [sys.executable, "-m", "robustbench_sf.cli", "train", "--task", "pick_cube", "--policy", "a2a",
           "--profile", "test", "--epochs", str(epochs), "--out", str(out), "--data", str(demo_dir)]
    env = {**os.environ, "PYTHONPATH": os.getcwd()}
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    log = tmp_path / "killed.log.jsonl"
    deadline = time.time() + 600  # only against a hang: a loaded machine took over 120 s for the first epoch
    while (time.time() < deadline and proc.poll() is None
           and not (log.exists() and log.read_text().count("\n") >= 1)):
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = log.read_text().count("\n")
    assert 1 <= done < epochs, f"the run was not interrupted mid-way ({done} epochs logged)"
    train_policy("a2a", "pick_cube", "test", epochs=epochs, out=out, data=demo_dir, progress=False)
    a, b = load_file(str(ref)), load_file(str(out))
    assert a.keys() == b.keys()
    for k in a:
        assert (a[k] == b[k]).all(), k
    assert log.read_text().count("\n") == epochs


def test_checkpoints_of_another_task_or_half_trained_are_refused_and_a_changed_config_retrains(demo_dir, tmp_path):
    from robustbench_sf.errors import SfbenchError
    from robustbench_sf.train.training import checkpoint_path
    out = tmp_path / "a.safetensors"
    train_policy("a2a", "pick_cube", "test", epochs=1, out=out, data=demo_dir, progress=False)
    assert checkpoint_path("a2a", "pick_cube", "test", out) == out
    with pytest.raises(SfbenchError, match="trained on pick_cube, not close_box"):
        checkpoint_path("a2a", "close_box", "test", out)
    half = tmp_path / "half.safetensors"
    train_policy("a2a", "pick_cube", "test", epochs=1, out=half, data=demo_dir, progress=False)
    meta = read_meta(half)
    meta["train"]["epochs_planned"] = 4  # what a killed 4-epoch run leaves behind after epoch 1
    from safetensors.torch import save_file
    save_file(load_file(str(half)), str(half), metadata={"sfbench": json.dumps(meta)})
    with pytest.raises(SfbenchError, match=r"half-trained \(1/4 epochs\)"):
        checkpoint_path("a2a", "pick_cube", "test", half)
    assert checkpoint_path("a2a", "pick_cube", "test", half, allow_partial=True) == half
    before = read_meta(out)["config"]
    train_policy("a2a", "pick_cube", "test", epochs=1, out=out, data=demo_dir, progress=False, flow_steps=3)
    after = read_meta(out)["config"]
    assert before["flow_steps"] == 6 and after["flow_steps"] == 3  # not the old checkpoint unchanged


def test_training_is_rebuildable_to_the_same_checkpoint_hash_and_another_demo_set_retrains(demo_dir, tmp_path):
    """Two fresh processes with one thread train the same bytes (what the reference manifest's
    checkpoint hash relies on); the same --out asked for other demos trains anew instead of
    returning the checkpoint of the old ones."""
    from robustbench_sf.train.checkpoint import file_hash

    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": os.getcwd()}

    def train(out, data):
        subprocess.run([sys.executable, "-m", "robustbench_sf.cli", "train", "--task", "pick_cube", "--policy",
                        "fm_dit", "--profile", "test", "--epochs", "1", "--data", str(data), "--out", str(out)],
                       check=True, env=env, capture_output=True)
        return file_hash(out)

    first, second = train(tmp_path / "a.safetensors", demo_dir), train(tmp_path / "b.safetensors", demo_dir)
    assert first == second
    other = tmp_path / "other"
    write_dataset(other, [synthetic_episode(60, size=32, seed=s) for s in range(5, 9)],
                  {"task": "pick_cube", "image_size": 32})
    assert train(tmp_path / "a.safetensors", other) != first
    assert read_meta(tmp_path / "a.safetensors")["train"]["dataset_hash"] != read_meta(
        tmp_path / "b.safetensors")["train"]["dataset_hash"]
