import io

import numpy as np
import pytest
from PIL import Image

from robustbench_sf.errors import SfbenchError
from robustbench_sf.train.data import DemoDataset, Episode, hold_action, write_dataset
from robustbench_sf.train.demos import generate_demos


def synthetic_episode(length: int, size: int = 16, seed: int = 0) -> Episode:
    r = np.random.default_rng(seed)
    return Episode(images=r.integers(0, 256, (length, size, size, 3), dtype=np.uint8),
                   states=r.normal(size=(length, 7)).astype(np.float32),
                   actions=r.normal(size=(length, 7)).astype(np.float32),
                   masks=r.random((length, size, size)) > 0.5,
                   object_poses=r.normal(size=(length, 7)).astype(np.float32), seed=seed)


def test_round_trip_is_exact(tmp_path):
    eps = [synthetic_episode(5, seed=1), synthetic_episode(3, seed=2)]
    write_dataset(tmp_path / "d", eps, {"image_size": 16})
    ds = DemoDataset(tmp_path / "d")
    assert len(ds) == 8
    for i, ep in enumerate(eps):
        back = ds.episode(i)
        for field in ("images", "states", "actions", "masks", "object_poses"):
            np.testing.assert_array_equal(getattr(back, field), getattr(ep, field))


def test_windows_pad_at_episode_edges(tmp_path):
    eps = [synthetic_episode(5, seed=1), synthetic_episode(4, seed=2)]
    write_dataset(tmp_path / "d", eps, {"image_size": 16})
    ds = DemoDataset(tmp_path / "d", n_obs_steps=3, history=2, horizon=4)
    w = ds.window(5)  # first step of episode 1
    assert w["images"].shape == (3, 16, 16, 3) and w["history"].shape == (2, 7) and w["future"].shape == (4, 7)
    np.testing.assert_array_equal(w["images"], np.repeat(eps[1].images[:1], 3, axis=0))
    np.testing.assert_array_equal(w["history"], np.stack([hold_action(eps[1].states[0], ds.action_center)] * 2))
    np.testing.assert_array_equal(w["future"], eps[1].actions[:4])
    w = ds.window(8)  # last step of episode 1: future padded with its last action
    np.testing.assert_array_equal(w["future"], np.repeat(eps[1].actions[3:4], 4, axis=0))
    np.testing.assert_array_equal(w["history"], eps[1].actions[1:3])


def test_missing_and_corrupt_datasets_give_clear_errors(tmp_path):
    with pytest.raises(SfbenchError, match="no demo dataset"):
        DemoDataset(tmp_path / "absent")
    write_dataset(tmp_path / "d", [synthetic_episode(2)], {"image_size": 16})
    (tmp_path / "d" / "steps.parquet").write_bytes(b"garbage")
    with pytest.raises(SfbenchError, match="corrupt demo dataset"):
        DemoDataset(tmp_path / "d")


def test_generated_demos_are_successful_expert_episodes(tmp_path):
    summary = generate_demos("pick_cube", 2, tmp_path / "demos", image_size=32, progress=False)
    ds = DemoDataset(tmp_path / "demos")
    assert summary["kept"] == 2 and ds.meta["n_kept"] == 2 and ds.meta["task"] == "pick_cube"
    assert ds.images.shape[1:] == (32, 32, 3)
    assert ds.masks.any(axis=(1, 2)).mean() > 0.5  # the cube is visible in most frames
    # the recorded lift: the cube ends well above where it started
    first, last = ds.episode(0).object_poses[0], ds.episode(0).object_poses[-1]
    assert last[2] - first[2] > 0.04


def test_demos_recorded_under_a_condition_start_where_it_puts_the_arm_and_say_so(tmp_path):
    """``--condition``: the same scenes, the arm started from init_joints' draw; meta names it."""
    toml = tmp_path / "wide.toml"
    toml.write_text('[conditions.wide_joints]\ndescription = "joints"\n'
                    'perturbations = [{name = "init_joints", std = 0.2}]\n')
    plain = generate_demos("pick_cube", 1, tmp_path / "plain", image_size=32, progress=False)
    moved = generate_demos("pick_cube", 1, tmp_path / "moved", image_size=32, progress=False,
                           condition="wide_joints", conditions_file=str(toml))
    a, b = DemoDataset(plain["path"]), DemoDataset(moved["path"])
    assert "condition" not in a.meta and b.meta["condition"]["name"] == "wide_joints"
    assert np.abs(a.episode(0).states[0][:3] - b.episode(0).states[0][:3]).max() > 0.005  # the gripper moved (m)
    np.testing.assert_allclose(a.episode(0).object_poses[0], b.episode(0).object_poses[0])  # same scene


def test_history_padding_stays_inside_the_training_distribution(tmp_path):
    """Demo actions with a constant rotation (0) and a constant closed gripper (+1), while the
    measured eef rotation at episode start is not 0: the padded history must normalise like the
    actions do (it normalised to about -254 and -4000 when padded with the measured rotation and an
    open gripper, with the constant dims scaled by the 1e-3 minimum range)."""
    from robustbench_sf.policies.nn.normalizer import MinMaxNormalizer

    eps = [synthetic_episode(6, seed=s) for s in range(3)]
    for ep in eps:
        ep.actions[:, 3:6] = 0.0
        ep.actions[:, 6] = 1.0
        ep.states[:, 3:6] = np.array([0.12, -0.25, 0.3], np.float32)  # a tilted start (init_joints)
    write_dataset(tmp_path / "d", eps, {"image_size": 16})
    ds = DemoDataset(tmp_path / "d", n_obs_steps=1, history=4, horizon=2)
    norm = MinMaxNormalizer.fit(ds.actions)
    padded = norm.normalize(ds.window(6)["history"])  # first step of episode 1: all padding
    assert np.all(np.abs(padded) <= 1.0 + 1e-6), padded
    np.testing.assert_array_equal(padded[:, 3:], 0.0)  # constant dims map to 0, not to +-thousands


def test_normalizer_maps_constant_dims_to_zero_and_back():
    from robustbench_sf.policies.nn.normalizer import MinMaxNormalizer

    data = np.array([[0.0, 1.0], [2.0, 1.0]], np.float32)
    norm = MinMaxNormalizer.fit(data)
    np.testing.assert_allclose(norm.normalize(np.array([[1.0, 5.0]])), [[0.0, 0.0]])
    np.testing.assert_allclose(norm.unnormalize(np.array([[1.0, 3.0]])), [[2.0, 1.0]])


def test_the_same_demos_regenerated_hash_the_same(tmp_path):
    """Two recordings of the same demos (different wall times, the second in two worker
    processes) have one dataset hash, so a checkpoint trained on either is the same file."""
    import json

    from robustbench_sf.train.data import dataset_hash
    from robustbench_sf.train.demos import generate_demos
    a = generate_demos("pick_cube", 2, tmp_path / "a", image_size=32, progress=False)["path"]
    b = generate_demos("pick_cube", 2, tmp_path / "b", image_size=32, progress=False, workers=2)["path"]
    assert json.loads((tmp_path / "a" / "meta.json").read_text())["seconds"] != \
        json.loads((tmp_path / "b" / "meta.json").read_text())["seconds"]
    assert dataset_hash(a) == dataset_hash(b)
    from robustbench_sf.util.provenance import blas_core, cpu_model  # where it was recorded: said, not hashed
    where = json.loads((tmp_path / "a" / "meta.json").read_text())["recorded_on"]
    assert where["cpu"] == cpu_model() and where["blas"] == blas_core()


def test_column_digests_name_the_part_of_a_demo_set_that_differs_and_ignore_the_encoder(tmp_path):
    """The dataset hash is of the files' bytes; the column digests are of the values: a re-encoded
    PNG (another zlib level) changes the hash but no digest, one changed pixel changes the image
    digest only."""
    import json

    import pyarrow as pa
    import pyarrow.parquet as pq

    from robustbench_sf.train.data import column_digests, dataset_hash, decode_png, write_dataset
    path = write_dataset(tmp_path / "a", [synthetic_episode(12, 16, s) for s in range(2)], {"task": "pick_cube"})
    meta = json.loads((path / "meta.json").read_text())
    assert meta["digests"] == column_digests(path) and set(meta["digests"]) >= {"state", "action", "image"}
    before, digests = dataset_hash(path), column_digests(path)

    def rewrite_images(change):
        table = pq.read_table(path / "steps.parquet")
        images = []
        for i, png in enumerate(table.column("image").to_pylist()):
            img = decode_png(png).copy()
            change(i, img)
            buf = io.BytesIO()
            Image.fromarray(img).save(buf, format="PNG", compress_level=9)
            images.append(buf.getvalue())
        table = table.set_column(table.column_names.index("image"), "image", pa.array(images, pa.binary()))
        pq.write_table(table, path / "steps.parquet", compression="zstd")

    rewrite_images(lambda i, img: None)  # same pixels, other PNG bytes
    assert dataset_hash(path) != before and column_digests(path) == digests
    rewrite_images(lambda i, img: img.__setitem__((0, 0, 0), img[0, 0, 0] ^ 1) if i == 3 else None)
    changed = {k for k, v in column_digests(path).items() if v != digests[k]}
    assert changed == {"image"}
