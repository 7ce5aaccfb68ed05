"""Demo export: the robomimic hdf5 layout, read back with h5py, holds exactly the dataset's arrays."""
import h5py
import numpy as np
from typer.testing import CliRunner

from robustbench_sf.cli import app
from robustbench_sf.data import DemoDataset
from test_training import demo_dir  # noqa: F401  (fixture: a synthetic pick_cube dataset at 32 px)


def test_robomimic_export_round_trips_every_episode(demo_dir, tmp_path):  # noqa: F811
    out = tmp_path / "demos.hdf5"
    res = CliRunner().invoke(app, ["export", "--data", str(demo_dir), "--out", str(out), "--format", "robomimic"])
    assert res.exit_code == 0, res.output
    ds = DemoDataset(demo_dir)
    with h5py.File(out, "r") as f:
        data = f["data"]
        assert sorted(data) == [f"demo_{i}" for i in range(5)] and data.attrs["total"] == len(ds)
        assert "pick_cube" in data.attrs["env_args"]
        for i in range(5):
            ep, d = ds.episode(i), data[f"demo_{i}"]
            assert d.attrs["num_samples"] == len(ep)
            np.testing.assert_array_equal(d["obs/agentview_image"][()], ep.images)
            np.testing.assert_array_equal(d["actions"][()], ep.actions)
            np.testing.assert_array_equal(np.concatenate([d["obs/robot0_eef_pos"][()], d["obs/robot0_eef_rot"][()],
                                                          d["obs/robot0_gripper"][()]], axis=1), ep.states)
            assert d["dones"][()].sum() == 1 and d["dones"][-1] == 1
        split = [n.decode() for n in f["mask/train"][()]] + [n.decode() for n in f["mask/valid"][()]]
        assert sorted(split) == sorted(data) and len(f["mask/valid"]) == 1
    again = CliRunner().invoke(app, ["export", "--data", str(demo_dir), "--out", str(out)])
    assert again.exit_code == 2 and "exists" in again.output  # never overwrites
    bad = CliRunner().invoke(app, ["export", "--data", str(demo_dir), "--out", str(tmp_path / "x"), "--format", "zip"])
    assert bad.exit_code == 2 and "unknown --format" in bad.output
