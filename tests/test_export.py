"""Demo export: the robomimic hdf5 layout, read back with h5py, holds exactly the dataset's arrays."""
import json
import subprocess
import sys

import h5py
import numpy as np
import pytest
from test_training import demo_dir  # noqa: F401  (fixture: a synthetic pick_cube dataset at 32 px)
from typer.testing import CliRunner

from robustbench_sf.cli import app
from robustbench_sf.train.data import DemoDataset


def test_robomimic_export_round_trips_every_episode(demo_dir, tmp_path):  # noqa: F811
    out = tmp_path / "demos.hdf5"
    res = CliRunner().invoke(app, ["export", "--data", str(demo_dir), "--out", str(out), "--format", "robomimic"])
    assert res.exit_code == 0, res.output
    ds = DemoDataset(demo_dir)
    with h5py.File(out, "r") as f:
        data = f["data"]
        assert sorted(data) == [f"demo_{i}" for i in range(5)] and data.attrs["total"] == len(ds)
        env_args = json.loads(data.attrs["env_args"])
        assert env_args["env_name"] == "pick_cube" and env_args["type"] == 1
        for i in range(5):
            ep, d = ds.episode(i), data[f"demo_{i}"]
            assert d.attrs["num_samples"] == len(ep)
            np.testing.assert_array_equal(d["obs/agentview_image"][()], ep.images)
            np.testing.assert_array_equal(d["actions"][()], ep.actions)
            np.testing.assert_array_equal(np.concatenate([d["obs/robot0_eef_pos"][()], d["obs/robot0_eef_rotvec"][()],
                                                          d["obs/robot0_gripper_width"][()]], axis=1), ep.states)
            np.testing.assert_array_equal(d["next_obs/robot0_eef_pos"][:-1], d["obs/robot0_eef_pos"][1:])
            assert d.attrs["model_file"].startswith("<mujoco")
            quat = d["obs/robot0_eef_quat"][()]
            np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0, atol=1e-5)
            assert d["dones"][()].sum() == 1 and d["dones"][-1] == 1
        split = [n.decode() for n in f["mask/train"][()]] + [n.decode() for n in f["mask/valid"][()]]
        assert sorted(split) == sorted(data) and len(f["mask/valid"]) == 1
    again = CliRunner().invoke(app, ["export", "--data", str(demo_dir), "--out", str(out)])
    assert again.exit_code == 2 and "exists" in again.output  # never overwrites
    bad = CliRunner().invoke(app, ["export", "--data", str(demo_dir), "--out", str(tmp_path / "x"), "--format", "zip"])
    assert bad.exit_code == 2 and "unknown --format" in bad.output


def test_lerobot_export_has_the_v3_layout_and_reads_back(tmp_path):
    """The LeRobot v3.0 layout, read back with pandas and imageio: frames, states and actions equal,
    the H.264 video within a few grey levels of the PNG frames, the index columns consistent.
    (LeRobot's own LeRobotDataset loads it too: docs/reference.md says how that was checked.)"""
    import json

    import imageio.v2 as imageio
    import pandas as pd

    from robustbench_sf.train.demos import generate_demos
    demos = generate_demos("pick_cube", 2, tmp_path / "demos", image_size=32, progress=False)["path"]
    out = tmp_path / "lerobot"
    res = CliRunner().invoke(app, ["export", "--data", demos, "--out", str(out), "--format", "lerobot"])
    assert res.exit_code == 0, res.output
    ds = DemoDataset(demos)
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["total_frames"] == len(ds) and info["fps"] == 20
    assert info["features"]["observation.images.front"]["dtype"] == "video"
    frames = pd.read_parquet(out / "data" / "chunk-000" / "file-000.parquet")
    np.testing.assert_array_equal(np.stack(frames["action"]), ds.actions)
    np.testing.assert_array_equal(np.stack(frames["observation.state"]), ds.states)
    assert (frames["index"] == np.arange(len(ds))).all()
    episodes = pd.read_parquet(out / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    tasks = pd.read_parquet(out / "meta" / "tasks.parquet")
    assert list(tasks.index) == ["pick up the red cube"] and list(episodes["tasks"][0]) == list(tasks.index)
    for i, ep in episodes.iterrows():
        rows = frames[frames["episode_index"] == i]
        assert (ep["dataset_from_index"], ep["dataset_to_index"]) == (rows["index"].min(), rows["index"].max() + 1)
        mp4 = out / "videos" / "observation.images.front" / "chunk-000" / f"file-{i:03d}.mp4"
        video = np.stack(imageio.mimread(mp4))
        assert video.shape == ds.episode(i).images.shape
        assert np.abs(video.astype(float) - ds.episode(i).images).mean() < 6  # lossy, but the same pictures
    stats = json.loads((out / "meta" / "stats.json").read_text())
    np.testing.assert_allclose(stats["action"]["max"], ds.actions.max(0), rtol=1e-6)
    res = CliRunner().invoke(app, ["export", "--data", demos, "--out", str(out), "--format", "lerobot"])
    assert res.exit_code == 2 and "exists" in res.output


@pytest.fixture(scope="module")
def robomimic_path(tmp_path_factory):
    """robomimic 0.3.0 installed without its dependencies (its dataset loader needs only h5py,
    numpy, torch, tqdm and termcolor, which sfbench has) into a temporary directory."""
    target = tmp_path_factory.mktemp("robomimic")
    res = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target),
                          "robomimic==0.3.0"], capture_output=True, text=True, timeout=600)
    if res.returncode != 0:
        pytest.skip(f"robomimic 0.3.0 could not be installed here: {res.stderr.strip().splitlines()[-1:]}")
    return target


def test_robomimics_own_sequence_dataset_reads_the_export(demo_dir, tmp_path, robomimic_path):  # noqa: F811
    out = tmp_path / "demos.hdf5"
    res = CliRunner().invoke(app, ["export", "--data", str(demo_dir), "--out", str(out), "--format", "robomimic"])
    assert res.exit_code == 0, res.output
    script = f"""
import sys
sys.path.insert(0, {str(robomimic_path)!r})
import robomimic.utils.obs_utils as ObsUtils
from robomimic.utils.dataset import SequenceDataset
low_dim = ["robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_width", "object"]
ObsUtils.initialize_obs_utils_with_obs_specs({{"obs": {{"low_dim": low_dim, "rgb": ["agentview_image"]}}}})
ds = SequenceDataset({str(out)!r}, obs_keys=low_dim + ["agentview_image"], dataset_keys=["actions", "rewards", "dones"],
                     seq_length=10)
item = ds[0]
import json
print(json.dumps([len(ds), item["actions"].shape, item["obs"]["agentview_image"].shape,
                  item["next_obs"]["robot0_eef_pos"].shape, item["obs"]["robot0_eef_quat"].shape]))
"""
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    n, actions, image, nxt, quat = json.loads(res.stdout.strip().splitlines()[-1])
    assert n == len(DemoDataset(demo_dir))  # one sample per step, with its window of 10
    assert actions == [10, 7] and image == [10, 32, 32, 3] and nxt == [10, 3] and quat == [10, 4]
