"""`sfbench replay` re-renders recorded demos from their simulator states: bit-identical at the
demos' own condition and size, changed only in the pixels under a visual condition or another size."""
import numpy as np
import pyarrow.parquet as pq
import pytest

from robustbench_sf.errors import SfbenchError
from robustbench_sf.train.data import DemoDataset
from robustbench_sf.train.demos import generate_demos
from robustbench_sf.train.replay import replay_dataset


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    out = tmp_path_factory.mktemp("replay") / "demos"
    generate_demos("close_box", 2, out, image_size=32, progress=False)
    return out


def test_replay_at_the_demos_condition_and_size_is_bit_identical(demos, tmp_path):
    replay_dataset(demos, tmp_path / "same", progress=False)
    a, b = DemoDataset(demos), DemoDataset(tmp_path / "same")
    assert a.sim_states is not None and len(a.sim_states) == len(a.images)
    np.testing.assert_array_equal(b.images, a.images)
    np.testing.assert_array_equal(b.masks, a.masks)


def test_replay_under_a_visual_condition_or_size_changes_only_the_pixels(demos, tmp_path):
    replay_dataset(demos, tmp_path / "l2", condition="level2", progress=False)
    replay_dataset(demos, tmp_path / "big", image_size=48, episodes=[1], video=tmp_path / "v.mp4", progress=False)
    a, lit, big = DemoDataset(demos), DemoDataset(tmp_path / "l2"), DemoDataset(tmp_path / "big")
    assert (lit.images != a.images).reshape(len(a.images), -1).any(axis=1).all()  # every frame re-lit
    np.testing.assert_array_equal(lit.masks, a.masks)  # the geometry is the same
    for field in ("states", "actions", "sim_states", "object_poses"):
        np.testing.assert_array_equal(getattr(lit, field), getattr(a, field))
    assert big.images.shape[1:] == (48, 48, 3) and len(big.episodes) == 1
    np.testing.assert_array_equal(big.actions, a.episode(1).actions)
    assert (tmp_path / "v.mp4").stat().st_size > 1000


def test_replay_refuses_physical_conditions_and_demos_without_states(demos, tmp_path):
    with pytest.raises(SfbenchError, match="visual perturbations only; translation changes the physics"):
        replay_dataset(demos, tmp_path / "pos", condition="pos", progress=False)
    old = tmp_path / "old"
    old.mkdir()
    (old / "meta.json").write_text((demos / "meta.json").read_text())
    pq.write_table(pq.read_table(demos / "steps.parquet").drop(["sim_state"]), old / "steps.parquet")
    with pytest.raises(SfbenchError, match="has no simulator states"):
        replay_dataset(old, tmp_path / "x", progress=False)
    with pytest.raises(SfbenchError, match="--episode 5 is not in"):
        replay_dataset(demos, tmp_path / "y", episodes=[5], progress=False)


def test_robomimic_export_carries_the_simulator_states(demos, tmp_path):
    import h5py

    from robustbench_sf.train.export import export
    out = export(demos, tmp_path / "d.hdf5", "robomimic")
    ds = DemoDataset(demos)
    with h5py.File(out, "r") as f:
        for i in range(len(ds.episodes)):
            np.testing.assert_array_equal(f[f"data/demo_{i}/states"][()], ds.episode(i).sim_states)
