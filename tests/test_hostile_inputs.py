"""Inputs are data, never code or paths: every bad input is one line naming it (exit 2), with
nothing on disk changed; names read from files resolve through the registry only."""
import errno
import json

import pytest
from safetensors.torch import load_file, save_file
from typer.testing import CliRunner

from robustbench_sf.cli import app
from robustbench_sf.errors import SfbenchError

runner = CliRunner()
RUN = ["run", "--task", "pick_cube", "--profile", "test", "--episodes", "1"]


def one_line_error(args, message, exit_code=2):
    res = runner.invoke(app, args)
    assert res.exit_code == exit_code, res.output
    assert message in res.output, res.output
    assert "Traceback" not in res.output and len(res.output.strip().splitlines()) == 1, res.output


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """A real (untrained) fm_dit checkpoint at the test profile's sizes."""
    from robustbench_sf.protocol.profiles import get_profile
    from robustbench_sf.registry import POLICIES
    from robustbench_sf.train.checkpoint import save_policy
    cls = POLICIES.get("fm_dit")
    path = tmp_path_factory.mktemp("ckpt") / "fm.safetensors"
    save_policy(cls(**get_profile("test").policy_overrides(cls)), path, train_meta={"task": "pick_cube"})
    return path


def edited(checkpoint, tmp_path, edit):
    """A copy of ``checkpoint`` whose sfbench header JSON went through ``edit`` (dict -> str)."""
    from safetensors import safe_open
    with safe_open(str(checkpoint), framework="pt") as f:
        meta = json.loads(f.metadata()["sfbench"])
    out = tmp_path / "edited.safetensors"
    save_file(load_file(str(checkpoint)), str(out), metadata={"sfbench": edit(meta)})
    return out


@pytest.mark.parametrize("edit, message", [
    (lambda m: "{not json", "metadata is not JSON"),
    (lambda m: "[1, 2]", "must be a JSON object"),
    (lambda m: json.dumps({**m, "config": {**m["config"], "wings": 2}}), "unknown config field 'wings'"),
    (lambda m: json.dumps({**m, "action_norm": "garbage"}), "'action_norm' is not a normaliser"),
    (lambda m: json.dumps({**m, "config": {**m["config"], "dit_dim": 1000000}}), "dit_dim=1000000 must be in"),
    (lambda m: json.dumps({**m, "config": {**m["config"], "dit_dim": 20000, "dit_depth": 8}}),
     "G-parameter model"),
    (lambda m: json.dumps({**m, "policy": "this:s"}), "holds a 'this:s' policy"),
    (lambda m: '{"a":' * 100000 + "1" + "}" * 100000, "metadata is not JSON"),
])
def test_hostile_checkpoint_headers_are_one_line(checkpoint, tmp_path, edit, message):
    import sys
    path = edited(checkpoint, tmp_path, edit)
    sys.modules.pop("this", None)
    one_line_error(RUN + ["--policy", "fm_dit", "--checkpoint", str(path), "--allow-partial"], message)
    assert "this" not in sys.modules  # the header's "module:attr" was never imported


def test_a_policy_name_in_a_header_is_never_imported(checkpoint, tmp_path):
    import sys

    from robustbench_sf.train.checkpoint import load_policy
    path = edited(checkpoint, tmp_path, lambda m: json.dumps({**m, "policy": "this:s"}))
    sys.modules.pop("this", None)
    with pytest.raises(SfbenchError, match="unknown policy 'this:s'"):
        load_policy(path)
    assert "this" not in sys.modules


def test_policy_names_in_records_are_never_imported(tmp_path):
    import sys

    from robustbench_sf.protocol.conditions import definition_id, get_condition
    from robustbench_sf.store.results import EpisodeKey, ResultsStore
    d = definition_id(get_condition("level0"), "pick_cube")
    ResultsStore(tmp_path).write(EpisodeKey("pick_cube", "level0", d, "antigravity:fly", "h", 42, 0),
                                 {"success": True})
    sys.modules.pop("antigravity", None)
    res = runner.invoke(app, ["table", "--task", "pick_cube", "--results", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "antigravity" not in sys.modules


@pytest.mark.parametrize("extra, message", [
    (["--policy", "random", "--seeds", "-5"], "--seeds must be in [0, 2**32), got -5"),
    (["--policy", "random", "--seeds", ""], "--seeds names no seed"),
    (["--policy", "random", "--seeds", " , "], "--seeds names no seed"),
    (["--policy", "os:system"], "policy 'os:system' is not a Policy subclass"),
    (["--policy", "a2a", "--checkpoint", "."], "is a directory, not a checkpoint file"),
    (["--policy", "random", "--episode-timeout", "-5"], "--episode-timeout must be a finite number >= 0"),
    (["--policy", "random", "--episode-timeout", "nan"], "--episode-timeout must be a finite number >= 0"),
    (["--policy", "random", "--episode-timeout", "inf"], "--episode-timeout must be a finite number >= 0"),
    (["--policy", "random", "--worker-memory", "-1"], "--worker-memory must be a finite number >= 0"),
    (["--policy", "random", "--episodes", "100000000"], "more than 1,000,000 episodes in one run"),
    (["--policy", "random", "--until-decided", "random"], "--until-decided takes two different policies"),
])
def test_bad_run_options_are_one_line(tmp_path, extra, message):
    one_line_error(RUN + ["--results", str(tmp_path / "r")] + extra, message)
    assert not (tmp_path / "r" / "pick_cube").exists()


def test_duplicate_seeds_and_too_many_workers_are_noted_and_fixed(tmp_path):
    res = runner.invoke(app, RUN + ["--policy", "expert", "--seeds", "42,42", "--workers", "1000",
                                    "--results", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "dropped duplicates, running 42" in res.output and "capped at this machine's" in res.output
    assert "1 episodes run" in res.output


@pytest.mark.parametrize("item, message", [
    ("dit_dim=abc", "dit_dim='abc' must be an integer"),
    ("dit_dim=-4", "dit_dim=-4 must be in [0,"),
    ("dit_dim=1e6", "dit_dim=1000000.0 must be an integer"),
    ("blind=3", "blind=3 must be true or false"),
])
def test_bad_config_values_are_one_line(tmp_path, item, message):
    one_line_error(["train", "--task", "pick_cube", "--policy", "fm_dit", "--profile", "test", "--set", item,
                    "--out", str(tmp_path / "x.safetensors"), "--data", str(tmp_path)], message)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("toml, message", [
    ('[conditions.late]\nperturbations = [{name = "displacement", trigger_step = 16.5}]\n',
     "trigger_step must be an integer control step"),
    ('[conditions."nl\\n"]\nperturbations = []\n', "names may use letters, digits"),
    ('[conditions.twice]\nperturbations = [{name = "lighting"}, {name = "lighting"}]\n',
     "names the perturbation 'lighting' twice"),
    ('conditions = 3', "'conditions' must be a table"),
    ('[conditions]\nodd = 3', "condition 'odd' must be a table"),
    ('[conditions.x]\nperturbations = {name = "lighting"}', "perturbations must be a list of tables"),
    ('[conditions.x]\nperturbations = [3]', "every perturbation must be a table"),
    ('[conditions.x]\nperturbations = [{name = "displacement", distance = -0.1}]', "distance=-0.1 is outside"),
    ('[conditions.x]\nperturbations = [{name = "lighting", tint = nan}]', "tint must be finite"),
    ('[conditions.x]\nperturbations = [{name = "lighting", tint = "red"}]', "tint must be a number"),
    ('[conditions.x]\ndescription = 5', "description must be a string"),
    ('[conditions."../../../../ESCAPED"]\nperturbations = []', "names may use letters, digits"),
    ('[conditions.level0]\nperturbations = [{name = "translation"}]', "redefines a built-in condition"),
])
def test_bad_condition_files_are_one_line_and_write_nothing(tmp_path, toml, message):
    path = tmp_path / "c.toml"
    path.write_text(toml + "\n")
    one_line_error(RUN + ["--policy", "random", "-c", "level0", "--conditions-file", str(path),
                          "--results", str(tmp_path / "r")], message)
    assert not (tmp_path / "r").exists() and not list(tmp_path.parent.glob("ESCAPED*"))


def test_demos_never_delete_what_sfbench_did_not_write(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "steps.parquet").write_bytes(b"my precious data")
    (mine / "meta.json").write_text('{"owner": "me"}')
    one_line_error(["demos", "--task", "pick_cube", "--n", "1", "--out", str(mine)], "is not an sfbench dataset")
    (mine / "notes.txt").write_text("x")
    one_line_error(["demos", "--task", "pick_cube", "--n", "1", "--out", str(mine)], "files sfbench did not write")
    assert (mine / "steps.parquet").read_bytes() == b"my precious data"


def test_train_data_without_meta_is_an_error_not_a_regeneration(tmp_path):
    (tmp_path / "d").mkdir()
    one_line_error(["train", "--task", "pick_cube", "--policy", "fm_dit", "--profile", "test", "--data",
                    str(tmp_path / "d"), "--out", str(tmp_path / "x.safetensors")], "is not a demo dataset")
    assert not list((tmp_path / "d").iterdir())


def test_corrupt_demo_datasets_are_one_line(tmp_path):
    from robustbench_sf.train.data import DemoDataset
    from robustbench_sf.train.demos import generate_demos
    good = tmp_path / "good"
    generate_demos("pick_cube", 1, good, image_size=32, progress=False)
    import pyarrow as pa
    import pyarrow.parquet as pq
    table = pq.read_table(good / "steps.parquet")
    for name, broken in {
        "nocol": table.drop(["action"]),
        "png": table.set_column(table.schema.get_field_index("image"), "image",
                                pa.array([b"not a png"] * len(table), pa.binary())),
    }.items():
        d = tmp_path / name
        d.mkdir()
        (d / "meta.json").write_text((good / "meta.json").read_text())
        pq.write_table(broken, d / "steps.parquet")
        with pytest.raises(SfbenchError, match="corrupt demo dataset"):
            DemoDataset(d)
    d = tmp_path / "nokey"
    d.mkdir()
    meta = json.loads((good / "meta.json").read_text())
    del meta["image_size"]
    (d / "meta.json").write_text(json.dumps(meta))
    (d / "steps.parquet").write_bytes((good / "steps.parquet").read_bytes())
    with pytest.raises(SfbenchError, match="missing 'image_size'"):
        DemoDataset(d)
    meta = json.loads((good / "meta.json").read_text())
    del meta["episodes"][0]["seed"]  # a meta.json without a seed
    (d / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(SfbenchError, match="needs integer index, seed, length and offset"):
        DemoDataset(d)


def test_a_full_disk_is_one_line_and_leaves_no_temp_file(tmp_path, monkeypatch):
    import pyarrow.parquet as pq

    from robustbench_sf.store.results import EpisodeKey, ResultsStore

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(pq, "write_table", full)
    store = ResultsStore(tmp_path)
    with pytest.raises(SfbenchError, match="No space left on device"):
        store.write(EpisodeKey("pick_cube", "level0", "d", "random", "h", 42, 0), {"success": True})
    assert not [p for p in tmp_path.rglob("*") if p.is_file()]


def test_a_perturbation_without_a_name_and_a_privileged_policy_without_bind_are_one_line(tmp_path, monkeypatch):
    from dataclasses import dataclass

    from robustbench_sf.perturbations.base import Perturbation
    from robustbench_sf.policies.base import RandomPolicy
    from robustbench_sf.registry import POLICIES
    from robustbench_sf.run.runner import RunSpec, run

    @dataclass(frozen=True)
    class Nameless(Perturbation):
        strength: float = 1.0
    with pytest.raises(ValueError, match="Nameless has no name"):
        Nameless()

    class Peeker(RandomPolicy):
        name = "peeker"
        privileged = True
    monkeypatch.setitem(POLICIES._items, "peeker_test", Peeker)  # registered for this test only
    with pytest.raises(SfbenchError, match="privileged but has no bind"):
        run(RunSpec("pick_cube", ("level0",), ("peeker_test",), (42,), 1, "test", results=str(tmp_path)),
            progress=False)


def test_module_path_policies_are_keyed_by_their_name_and_may_not_take_a_registered_one(tmp_path, monkeypatch):
    from robustbench_sf.run.runner import RunSpec, run
    (tmp_path / "mypols.py").write_text(
        "from robustbench_sf.policies.base import RandomPolicy\n"
        "class Mine(RandomPolicy):\n    name = 'mine'\n"
        "class Impostor(RandomPolicy):\n    name = 'expert'\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "runs"
    run(RunSpec("pick_cube", ("level0",), ("mypols:Mine",), (42,), 1, "test", results=str(out)), progress=False,
        isolate=False)
    from robustbench_sf.store.results import ResultsStore
    assert set(ResultsStore(out).read()["policy"]) == {"mine"}
    with pytest.raises(SfbenchError, match="calls itself 'expert', the name of a registered policy"):
        run(RunSpec("pick_cube", ("level0",), ("mypols:Impostor",), (42,), 1, "test", results=str(out)),
            progress=False)


def test_a_full_disk_while_saving_a_checkpoint_or_a_dataset_is_one_line_and_keeps_the_old_file(tmp_path,
                                                                                               monkeypatch):
    import robustbench_sf.train.checkpoint as ckpt
    import robustbench_sf.train.data as data
    old = tmp_path / "c.safetensors"
    old.write_bytes(b"old checkpoint")

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(ckpt, "save_file", full)
    with pytest.raises(SfbenchError, match="No space left on device"):
        ckpt.atomic_save({}, {}, old)
    assert old.read_bytes() == b"old checkpoint" and not list(tmp_path.glob("*.tmp"))
    monkeypatch.setattr(data.pq, "write_table", full)
    with pytest.raises(SfbenchError, match="could not write the dataset .*No space left"):
        data.write_dataset(tmp_path / "ds", [], {})
    assert not (tmp_path / "ds").exists() and not (tmp_path / "ds.tmp").exists()


@pytest.mark.parametrize("where", ["fifo", "dir", "under_file"])
def test_json_never_replaces_what_is_not_a_regular_file(tmp_path, where):
    import os
    target = tmp_path / "summary.json"
    if where == "fifo":
        os.mkfifo(target)
    elif where == "dir":
        target.mkdir()
    else:
        (tmp_path / "afile").write_text("x")
        target = tmp_path / "afile" / "summary.json"
    one_line_error(RUN + ["--policy", "random", "--results", str(tmp_path / "r"), "--json", str(target)],
                   "not a regular file" if where != "under_file" else "is not a directory")
    assert not (tmp_path / "r" / "pick_cube").exists()
    assert (where != "fifo") or __import__("stat").S_ISFIFO(os.stat(target).st_mode)


@pytest.mark.parametrize("args, message", [
    (["run", "--task", "[/x]", "--policy", "random"], "unknown task '[/x]'"),  # rich markup is text
    (["run", "--task", "pick_cube", "--policy", "a2a", "--checkpoint", "FIFO"], "is a FIFO, not a regular file"),
    (["run", "--task", "pick_cube", "--policy", "random", "--conditions-file", "FIFO"], "is a FIFO, not a regular"),
    (["run", "--task", "pick_cube", "--policy", "random", "--conditions-file", "/dev/zero"], "is a device or socket"),
    (["--protocol", "FIFO.toml", "list"], "protocol file FIFO.toml is a FIFO"),
    (["latency", "--repeats", "0", "--policy", "fm_dit"], "--repeats must be a positive integer, got 0"),
    (["latency", "--threads", "-1", "--policy", "fm_dit"], "--threads must be a positive integer, got -1"),
    (["latency", "--policy", "random"], "'random' has none"),
    (["serve", "--port", "99999", "--policy", "random"], "--port must be in [0, 65535], got 99999"),
    (["demos", "--task", "pick_cube", "--n", "1", "--image-size", "-5", "--out", "d"], "--image-size must be an"),
    (["demos", "--task", "pick_cube", "--n", "1", "--image-size", "1000", "--out", "d"], "in [8, 480] pixels"),
    (["demos", "--task", "pick_cube", "--n", "1", "--train-jitter", "inf", "--out", "d"], "--train-jitter must be"),
    (["demos", "--task", "pick_cube", "--n", "1", "--seed", "-1", "--out", "d"], "--seed must be in [0, 2**32)"),
    (["expert", "--task", "pick_cube", "--episodes", "1", "--seed", "-1"], "--seed must be in [0, 2**32)"),
    (["replay", "--data", "DATA", "--out", "DATA"], "is the dataset being replayed"),
    (["run", "--task", "pick_cube", "--policy", "random", "--conditions-file", "DEEP.toml"], "nested too deep"),
    (["--protocol", "DEEP.toml", "list"], "cannot read the protocol"),
])
def test_more_hostile_inputs_are_one_line_and_write_nothing(tmp_path, monkeypatch, args, message):
    import os
    monkeypatch.chdir(tmp_path)
    os.mkfifo("FIFO")
    os.mkfifo("FIFO.toml")
    (tmp_path / "DATA").mkdir()
    (tmp_path / "DEEP.toml").write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")
    monkeypatch.setenv("SFBENCH_PROTOCOL", "")
    before = sorted(p.name for p in tmp_path.iterdir())
    one_line_error(args, message)
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_a_port_in_use_is_one_line():
    import socket
    with socket.create_server(("127.0.0.1", 0)) as taken:
        port = taken.getsockname()[1]
        one_line_error(["serve", "--port", str(port), "--policy", "random"], f"cannot serve on 127.0.0.1:{port}")


@pytest.fixture(scope="module")
def small_store(tmp_path_factory):
    """Two real random-policy episodes on pick_cube (test profile)."""
    from robustbench_sf.run.runner import RunSpec, run
    root = tmp_path_factory.mktemp("store") / "runs"
    run(RunSpec("pick_cube", ("level0",), ("random",), (42,), 2, "test", results=str(root)), workers=1,
        progress=False, isolate=False)
    return root


def _edit_record(path, **changes):
    import pyarrow as pa
    import pyarrow.parquet as pq
    rows = pq.read_table(path).to_pylist()
    for r in rows:
        r.update(changes)
    pq.write_table(pa.Table.from_pylist(rows), path)


@pytest.mark.parametrize("forge, message", [
    (lambda ep0, root: _edit_record(ep0, policy="expert"), "is not the episode its path names"),
    (lambda ep0, root: _edit_record(ep0, success=None), "without a boolean success"),
    (lambda ep0, root: _edit_record(ep0, seed=None), "without a boolean success or an integer seed"),
    (lambda ep0, root: (ep0.parent.parent / "seed43").mkdir() or __import__("shutil").copy(
        ep0, ep0.parent.parent / "seed43" / ep0.name), "is not the episode its path names"),
    (lambda ep0, root: __import__("shutil").copy(ep0, root / "pick_cube.parquet"), "two records of one episode"),
])
def test_records_whose_content_disagrees_with_their_path_are_refused_in_one_line(small_store, tmp_path, forge,
                                                                                message):
    import shutil
    root = tmp_path / "runs"
    shutil.copytree(small_store, root)
    ep0 = next(p for p in root.rglob("ep00000.parquet"))
    forge(ep0, root)
    one_line_error(["table", "--task", "pick_cube", "--results", str(root)], message)


def test_a_directory_named_like_a_record_is_not_a_record(small_store, tmp_path):
    import shutil
    root = tmp_path / "runs"
    shutil.copytree(small_store, root)
    (next(p for p in root.rglob("ep00000.parquet")).parent / "ep00009.parquet").mkdir()
    res = runner.invoke(app, ["table", "--task", "pick_cube", "--results", str(root)])
    assert res.exit_code == 0 and "| random |" in res.output, res.output


@pytest.mark.parametrize("args, message", [
    (["table", "--task", "pick_cube", "--out", "DIR"], "--out DIR is a directory; name a file"),
    (["table", "--task", "pick_cube", "--out", "FILE/x.md"], "FILE is a file, not a directory"),
    (["report", "--out", "FILE"], "--out FILE: FILE is a file, not a directory"),
    (["report", "--task", "pick_cube", "--out", "DIR"], "--out DIR is a directory; name a file"),
    (["plot", "--task", "pick_cube", "--out", "x.txt"], "the file must end in .png"),
    (["train", "--task", "pick_cube", "--policy", "fm_dit", "--profile", "test", "--plot", "loss.txt"],
     "--plot loss.txt: the file must end in .png"),
])
def test_bad_output_paths_are_one_line_before_any_work(small_store, tmp_path, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "DIR").mkdir()
    (tmp_path / "FILE").write_text("mine")
    extra = [] if args[0] == "train" else ["--results", str(small_store)]
    one_line_error(args + extra, message)
    assert (tmp_path / "FILE").read_text() == "mine" and not list((tmp_path / "DIR").iterdir())
    assert not (tmp_path / "checkpoints").exists()  # train refused before training


@pytest.mark.parametrize("field, value, message", [
    ("workspace", (0.1, 0.2, 0.3), "workspace must be (x_min, x_max, y_min, y_max)"),
    ("workspace", (0.2, 0.1, -0.1, 0.1), "x_min < x_max"),
    ("nominal_xy", (0.5, 0.0), "must be an (x, y) inside the workspace"),
    ("horizon", 0, "horizon must be a positive integer"),
])
def test_a_task_config_of_the_wrong_shape_is_one_line_when_built(field, value, message):
    from robustbench_sf.train.demos import make_task
    with pytest.raises(SfbenchError, match=message.replace("(", "\\(").replace(")", "\\)")):
        make_task("pick_cube", **{field: value})


def test_foreign_temp_siblings_are_neither_adopted_nor_deleted(tmp_path):
    """A user's own ``X.tmp/`` or ``.X.tmp/`` beside a dataset or an export: sfbench writes through a
    temp directory it created itself and leaves theirs alone."""
    for name in ("d.tmp", ".d.tmp", ".lr.tmp"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "theirs.txt").write_text("mine")
    res = runner.invoke(app, ["demos", "--task", "pick_cube", "--n", "1", "--image-size", "32", "--out",
                              str(tmp_path / "d")])
    assert res.exit_code == 0, res.output
    assert not (tmp_path / "d" / "theirs.txt").exists()
    res = runner.invoke(app, ["export", "--data", str(tmp_path / "d"), "--out", str(tmp_path / "lr"),
                              "--format", "lerobot"])
    assert res.exit_code == 0, res.output
    for name in ("d.tmp", ".d.tmp", ".lr.tmp"):
        assert (tmp_path / name / "theirs.txt").read_text() == "mine", name
    assert sorted(p.name for p in tmp_path.iterdir()) == [".d.tmp", ".lr.tmp", "d", "d.tmp", "lr"]


@pytest.mark.parametrize("args, message", [
    (["plan", "--effect", "0.2", "--discordance", "0.3", "--seeds", "0"], "--seeds must be at least 1, got 0"),
    (["plan", "--effect", "1e-9", "--discordance", "0.3"], "paired episodes would be needed (more than 2000)"),
    (RUN + ["--policy", "random", "--record", "-1"], "--record must be 0 or more videos"),
    (RUN + ["--policy", "random", "--policy", "expert", "--until-decided", "expert:random", "--json", "s.json"],
     "--json writes one run's summary"),
    (["store", "compact", "--results", "runs", "--out", "runs/ref"], "is inside --results runs"),
    (["store", "compact", "--results", "runs", "--out", "runs"], "is inside --results runs"),
    (["store", "compact", "--results", "runs", "--out", "FILE"], "--out FILE exists and is not a directory"),
    (["store", "compact", "--results", "runs", "--out", "/dev/null"], "--out /dev/null exists and is not a directory"),
])
def test_third_round_bad_inputs_are_one_line_and_write_nothing(small_store, tmp_path, monkeypatch, args, message):
    import shutil
    monkeypatch.chdir(tmp_path)
    shutil.copytree(small_store, tmp_path / "runs")
    (tmp_path / "FILE").write_text("mine")
    before = sorted(str(p) for p in tmp_path.rglob("*"))
    one_line_error(args, message)
    assert sorted(str(p) for p in tmp_path.rglob("*")) == before and (tmp_path / "FILE").read_text() == "mine"


@pytest.mark.parametrize("marker", [{}, [], {"rule": "decided:a:b:c", "alpha": 0}, "text"])
def test_a_malformed_sequential_marker_is_skipped_not_a_traceback(small_store, tmp_path, marker):
    import shutil
    root = tmp_path / "runs"
    shutil.copytree(small_store, root)
    where = root / ".sequential" / "pick_cube" / "level0"
    where.mkdir(parents=True)
    (where / "decided__a__b.json").write_text(json.dumps(marker))
    res = runner.invoke(app, ["table", "--task", "pick_cube", "--results", str(root)])
    assert res.exit_code == 0 and "| random |" in res.output and "Traceback" not in res.output, res.output


def test_store_declare_refuses_bad_threads_and_a_cpu_that_would_break_the_page(tmp_path):
    import shutil
    ref = tmp_path / "ref"
    shutil.copytree(__import__("pathlib").Path(__file__).resolve().parents[1] / "results" / "reference", ref)
    base = ["store", "declare", "--task", "push_cube", "--policy", "a2a", "--commit", "47d8f89", "--out", str(ref),
            "--evidence", "landing commit"]
    before = (ref / "manifest.json").read_text()
    one_line_error(base + ["--threads", "-5"], "--threads must be a positive number of torch threads, got -5")
    one_line_error(base + ["--cpu", "A|B|C"], "--cpu must be a CPU model name on one line")
    assert (ref / "manifest.json").read_text() == before


def _link_seed_dir(root, outside):
    """Move a seed directory's records outside the store and leave a link in its place."""
    import shutil
    seed = next(p for p in root.rglob("seed42") if p.is_dir())
    shutil.move(str(seed), str(outside))
    seed.symlink_to(outside, target_is_directory=True)


def _link_record(root, outside):
    ep0 = next(root.rglob("ep00000.parquet"))
    outside.mkdir()
    (outside / ep0.name).write_bytes(ep0.read_bytes())
    ep0.unlink()
    ep0.symlink_to(outside / ep0.name)


def _link_current(root, outside):
    outside.mkdir()
    (outside / "hostname").write_text("deadbeef\n")
    current = next(p for p in (root / ".current").glob("*/*"))
    current.unlink()
    current.symlink_to(outside / "hostname")


@pytest.mark.parametrize("link", [_link_seed_dir, _link_record, _link_current])
@pytest.mark.parametrize("command", ["table", "run", "compact"])
def test_a_store_never_reads_or_writes_through_a_link(small_store, tmp_path, link, command):
    """A link below a store's root (a seed directory, a record, ``.current``) is refused in one
    line by a read (``table``, ``store compact``) and by a run, and nothing is written through it."""
    import shutil
    root, outside = tmp_path / "runs", tmp_path / "elsewhere"
    shutil.copytree(small_store, root, symlinks=True)
    link(root, outside)
    before = sorted((p.name, p.stat().st_size) for p in outside.rglob("*"))
    args = {"table": ["table", "--task", "pick_cube", "--results", str(root)],
            "run": ["run", "--task", "pick_cube", "--policy", "random", "--profile", "test", "--episodes", "3",
                    "--seeds", "42", "--results", str(root), "--workers", "1"],
            "compact": ["store", "compact", "--results", str(root), "--out", str(tmp_path / "c.parquet")]}[command]
    one_line_error(args, "is a link; a results store reads and writes only real paths inside")
    assert sorted((p.name, p.stat().st_size) for p in outside.rglob("*")) == before
    assert not (tmp_path / "c.parquet").exists()


def test_a_gl_backend_that_cannot_render_is_one_line_before_any_episode(tmp_path):
    """MUJOCO_GL=osmesa on a machine without OSMesa: exit 2 and one line, no record written (not a
    recorded 'scene setup failed' fault per episode)."""
    import ctypes.util
    import os
    import subprocess
    import sys
    if ctypes.util.find_library("OSMesa"):
        pytest.skip("OSMesa is installed here: the osmesa backend renders")
    env = {**os.environ, "MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"}
    res = subprocess.run([sys.executable, "-m", "robustbench_sf", "run", "--task", "pick_cube", "--policy", "random",
                          "--profile", "test", "--episodes", "1", "--seeds", "42", "--workers", "1",
                          "--results", str(tmp_path / "runs")], capture_output=True, text=True, env=env, timeout=300)
    out = (res.stdout + res.stderr).strip()
    assert res.returncode == 2 and "MUJOCO_GL=osmesa cannot render on this machine" in out, out
    assert "Traceback" not in out and len(out.splitlines()) == 1, out
    assert not list((tmp_path / "runs").rglob("*.parquet"))


def test_an_outcome_edited_without_its_trajectory_is_refused(small_store, tmp_path):
    """The same scene and the same executed actions under another policy's key, with the success
    flipped: the outcome disagrees with the trajectory, and ``table`` refuses in one line."""
    import shutil

    import pyarrow.parquet as pq
    root = tmp_path / "runs"
    shutil.copytree(small_store, root)
    ep0 = next(root.rglob("ep00000.parquet"))
    policy_dir = ep0.parents[2]
    twin = policy_dir.parent / "twin" / ep0.relative_to(policy_dir)
    twin.parent.mkdir(parents=True)
    shutil.copy(ep0, twin)
    success = pq.read_table(ep0).column("success")[0].as_py()
    _edit_record(twin, policy="twin")
    res = runner.invoke(app, ["table", "--task", "pick_cube", "--results", str(root)])
    assert res.exit_code == 0, res.output  # the same outcome: a deterministic twin is consistent
    _edit_record(twin, success=not success)
    one_line_error(["table", "--task", "pick_cube", "--results", str(root)],
                   "two records of one scene with the same executed actions disagree on the outcome")


@pytest.mark.parametrize("changes, message", [
    ({"task": "../../../../elsewhere/PWNED"}, "is not a valid name"),
    ({"condition": "a/b"}, "is not a valid name"),
    ({"batch": "ten"}, "batch 'ten' is not a positive integer"),
])
@pytest.mark.parametrize("command", ["table", "report"])
def test_a_compacted_record_with_a_forged_name_or_batch_is_one_line_before_any_file(small_store, tmp_path, changes,
                                                                                 message, command):
    """Names read from records reach paths and plot files (``report``): a compacted file whose rows
    carry a traversal path or a non-integer batch is refused before anything is written."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    root = tmp_path / "runs"
    root.mkdir()
    rows = pq.read_table(next(small_store.rglob("ep00000.parquet"))).to_pylist()
    for r in rows:
        r.update(changes)
    pq.write_table(pa.Table.from_pylist(rows), root / "pick_cube.parquet")
    out = tmp_path / "report"
    args = {"table": ["table", "--task", "pick_cube"], "report": ["report", "--out", str(out)]}[command]
    one_line_error(args + ["--results", str(root)], message)
    assert not out.exists() and not (tmp_path / "elsewhere").exists()


@pytest.mark.parametrize("plant, args, message", [
    (lambda root: (root / ".current" / "pick_cube").mkdir(parents=True, exist_ok=True) or
     (root / ".current" / "pick_cube" / "random").write_bytes(b"\xff\xfe\x00bad"),
     ["table", "--task", "pick_cube"], "is not a checkpoint id sfbench wrote (not text)"),
    (lambda root: (root / ".sweeps").mkdir() or (root / ".sweeps" / "translation-max_offset.toml").write_text("[[[x"),
     ["sweep", "--task", "pick_cube", "--policy", "random", "--perturbation", "translation", "--param",
      "max_offset", "--values", "0,0.05", "--no-run"], "not a sweep file sfbench can read"),
    (lambda root: None, ["sweep", "--task", "pick_cube", "--policy", "random", "--perturbation", "translation",
                         "--param", "max_offset", "--values", "0,0.07", "--no-run"], "no records of these doses"),
])
def test_unreadable_store_side_files_are_one_line(small_store, tmp_path, plant, args, message):
    """A non-UTF-8 ``.current`` file, a corrupt ``.sweeps`` TOML, ``sweep --no-run`` of doses never run:
    one line, exit 2, no traceback."""
    import shutil
    root = tmp_path / "runs"
    shutil.copytree(small_store, root)
    plant(root)
    one_line_error(args + ["--results", str(root)], message)


def test_a_full_disk_under_table_out_is_one_line_not_a_traceback(small_store):
    res = runner.invoke(app, ["table", "--task", "pick_cube", "--results", str(small_store), "--out", "/dev/full"])
    assert res.exit_code == 2 and "Traceback" not in res.output, res.output
    assert res.output.strip().splitlines()[-1] == "error: cannot read or write: No space left on device", res.output


REFERENCE = __import__("pathlib").Path(__file__).resolve().parents[1] / "results" / "reference"
FORGED_MANIFESTS = {
    "conditions a list": (lambda m: m["tasks"]["push_cube"].__setitem__("conditions", ["level0"]),
                          "tasks.push_cube.conditions must be a table"),
    "no checkpoint": (lambda m: m["tasks"]["push_cube"]["policies"]["a2a"].pop("checkpoint"),
                      "tasks.push_cube.policies.a2a.checkpoint must be a checkpoint id"),
    "policies a string": (lambda m: m["tasks"]["push_cube"].__setitem__("policies", "a2a"),
                          "tasks.push_cube.policies must be a table"),
    "policies null": (lambda m: m["tasks"]["push_cube"].__setitem__("policies", None),
                      "tasks.push_cube.policies must be a table of policy -> entry, got null"),
    "a task that is a list": (lambda m: m["tasks"].__setitem__("push_cube", []), "tasks.push_cube must be a table"),
    "digests removed": (lambda m: m["tasks"]["push_cube"].pop("digests"), "tasks.push_cube.digests must hold"),
    "episodes a word": (lambda m: m["tasks"]["push_cube"].__setitem__("episodes", "many"),
                        "tasks.push_cube.episodes must be a count"),
}


def _forged_reference(tmp_path, forgery):
    import shutil
    forge, message = FORGED_MANIFESTS[forgery]
    ref = tmp_path / "ref"
    shutil.copytree(REFERENCE, ref)
    manifest = json.loads((ref / "manifest.json").read_text())
    forge(manifest)
    (ref / "manifest.json").write_text(json.dumps(manifest))
    return ref, message


@pytest.mark.parametrize("forgery", sorted(FORGED_MANIFESTS))
def test_a_forged_manifest_is_refused_naming_the_field_when_read(tmp_path, forgery):
    """A manifest is checked whole when it is read (every field a reader uses); a manifest without
    digests could hide an edit, so it is refused too."""
    from robustbench_sf.store.manifest import read_manifest
    ref, message = _forged_reference(tmp_path, forgery)
    with pytest.raises(SfbenchError, match=__import__("re").escape(message)):
        read_manifest(ref)


def test_every_command_that_reads_a_manifest_refuses_a_forged_one_in_one_line(tmp_path):
    ref, message = _forged_reference(tmp_path, "digests removed")
    before = (ref / "manifest.json").read_text()
    for args in (["table", "--task", "push_cube", "--results", str(ref)],
                 ["table", "--task", "push_cube", "--results", str(tmp_path / "none"), "--reference", str(ref)],
                 ["plan", "--pilot", str(ref), "--task", "push_cube", "--compare", "a2a:slotflow"],
                 ["store", "declare", "--task", "push_cube", "--policy", "a2a", "--commit", "abcdef1",
                  "--evidence", "x", "--out", str(ref)],
                 ["store", "verify", "--results", str(ref)],
                 ["report", "--results", str(ref), "--out", str(tmp_path / "pages")]):
        one_line_error(args, message)
    assert (ref / "manifest.json").read_text() == before and not (tmp_path / "pages").exists()


def test_table_reference_without_records_of_ones_own_is_one_line(tmp_path):
    one_line_error(["table", "--task", "push_cube", "--results", str(tmp_path / "none"), "--reference",
                    str(REFERENCE)], "no records of yours in")


@pytest.mark.parametrize("fmt, out, message", [
    ("robomimic", "FILE/x.hdf5", "--out FILE/x.hdf5: FILE is a file, not a directory"),
    ("lerobot", "FILE/x", "--out FILE/x: FILE is a file, not a directory"),
    ("robomimic", "/dev/null/x.hdf5", "/dev/null is a file, not a directory"),
])
def test_export_under_a_file_is_one_line_before_reading_the_dataset(tmp_path, monkeypatch, fmt, out, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "FILE").write_text("mine")
    one_line_error(["export", "--data", "nowhere", "--out", out, "--format", fmt], message)
    assert (tmp_path / "FILE").read_text() == "mine"


SWEEP = ["sweep", "--task", "pick_cube", "--policy", "random", "--profile", "test", "--episodes", "1", "--seeds",
         "42", "--results", "sw"]


@pytest.mark.parametrize("extra, message", [
    (["--perturbation", "translation", "--param", "max_offset", "--values", "0,,0.05,"], "has an empty value"),
    (["--perturbation", "translation", "--param", "max_offset", "--values", "0:0.15:100000000"],
     "asks for 100,000,000 doses; a sweep takes at most 100"),
    (["--perturbation", "translation", "--param", "max_offset", "--values", ",".join(map(str, range(101)))],
     "names 101 doses"),
    (["--perturbation", "displacement", "--param", "trigger_step", "--values", "0,2.5"],
     "'displacement.trigger_step' is an integer; --values 2.5 is not one"),
    (["--perturbation", "faulty_perturbations:WordyDose", "--param", "strength", "--values", "0,1"],
     "'faulty_perturbations:WordyDose.strength' is not numeric (default 'some')"),
])
def test_bad_sweep_values_are_one_line_at_once(tmp_path, monkeypatch, extra, message):
    monkeypatch.chdir(tmp_path)
    one_line_error(SWEEP + extra, message)
    assert not (tmp_path / "sw").exists()


def test_an_integer_parameter_declared_int_or_none_is_swept_in_integers(tmp_path):
    """``displacement.trigger_step`` defaults to None (the task's step): its doses are control
    steps, written as integers the perturbation accepts, never floats it refuses."""
    from robustbench_sf.tools.sweep import parse_values, sweep_conditions
    path, names = sweep_conditions("displacement", "trigger_step", parse_values("0:20:3"), tmp_path)
    assert names == ["displacement-trigger_step-0", "displacement-trigger_step-10", "displacement-trigger_step-20"]
    assert "trigger_step = 10}" in path.read_text() and "10.0" not in path.read_text()


@pytest.mark.parametrize("plugin, message", [
    ("faulty_perturbations:BrokenReset", "raised RuntimeError: my plugin has a bug (at faulty_perturbations.py"),
    ("faulty_perturbations:WordyDose", "strength must be a finite number, got 'some'"),
])
def test_a_plugin_perturbation_that_raises_or_declares_a_word_as_its_dose_fails_selftest_in_one_line(plugin,
                                                                                                       message):
    one_line_error(["selftest", "--perturbation", plugin, "--task", "pick_cube", "--episodes", "1"], message)


PROTOCOL = """[protocol]
name = "lab"
default_condition = "level0"
conditions = ["level0", "level1"]
policies = ["random", "fm_dit"]
"""


@pytest.mark.parametrize("extra, args, message", [
    ('level_name = "{x}"\n', RUN + ["--policy", "random", "--level", "1"],
     "level_name '{x}' must hold one {n} placeholder"),
    ('expert = ["expert"]\n', ["selftest", "--perturbation", "lighting", "--task", "pick_cube", "--episodes", "1"],
     "[protocol] expert must be a string, got list"),
    ('[overrides.test.fm_dit]\ndit_dim = "big"\n', ["train", "--task", "pick_cube", "--policy", "fm_dit",
                                                    "--profile", "test", "--epochs", "1", "--data", "d"],
     "protocol 'lab' [overrides.test.fm_dit]: dit_dim='big' must be an integer"),
    ('[epochs.test]\nfm_dit = 0\n', ["train", "--task", "pick_cube", "--policy", "fm_dit", "--profile", "test",
                                     "--data", "d"], "[epochs.test] fm_dit must be a positive integer, got 0"),
    ('[demos.test]\npick_cube = 3\n', ["train", "--task", "pick_cube", "--policy", "fm_dit", "--profile", "test"],
     "[demos.test] pick_cube must be a condition name, got 3"),
    ('[demos.test]\npick_cube = "level9"\n', ["train", "--task", "pick_cube", "--policy", "fm_dit", "--profile",
                                              "test"], "unknown condition 'level9'"),
])
def test_a_protocol_file_of_the_wrong_types_is_one_line(tmp_path, monkeypatch, extra, args, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "lab.toml").write_text(PROTOCOL + extra)
    monkeypatch.setenv("SFBENCH_PROTOCOL", str(tmp_path / "lab.toml"))  # restored after the test (the CLI sets it)
    if "train" in args:  # the override is read when the policy is built, after the demos exist
        from robustbench_sf.train.demos import generate_demos
        generate_demos("pick_cube", 1, tmp_path / "d", image_size=32)
    one_line_error(["--protocol", "lab.toml", *args], message)
