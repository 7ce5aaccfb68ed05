"""A protocol is one registered object: a user's TOML protocol of two conditions and two policies
gets `reproduce`, `table` and `report` exactly as the paper's does, and the paper's own protocol
carries what the core used to hard-code."""
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from short_tasks import SOLVABLE_TASK as TASK
from typer.testing import CliRunner

from robustbench_sf.cli import app
from robustbench_sf.errors import SfbenchError
from robustbench_sf.protocol.definition import current, load_toml
from robustbench_sf.registry import POLICIES

LAB = f"""
[protocol]
name = "lab"
description = "two conditions, two policies"
default_task = "{TASK}"  # pick_cube cut to 100 steps: the expert still lifts the cube
default_condition = "level0"
conditions = ["level0", "level2"]
policies = ["random", "expert"]
report = [["lab", "Lab table"]]
comparisons = [["expert", "random"]]
summary = ["expert", "random"]
expert = "expert"

[tables.lab]
columns = [["level0", "Nominal"], ["level2", "Shifted"]]
rows = ["random", "expert"]
"""


def test_a_toml_protocol_drives_reproduce_table_and_report(tmp_path, monkeypatch):
    proto = tmp_path / "lab.toml"
    proto.write_text(LAB)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("SFBENCH_PROTOCOL", str(proto))  # restored after the test (the CLI sets it too)
    cli = CliRunner()
    res = cli.invoke(app, ["--protocol", str(proto), "reproduce", "--profile", "test", "--episodes", "1",
                           "--results", "runs", "--out-dir", "out"])
    assert res.exit_code == 0, res.output
    assert "4 episodes run" in res.output  # 2 conditions x 2 policies x 1 seed x 1 episode, nothing else
    assert (tmp_path / "out" / f"{TASK}_test_lab.md").read_text().startswith("| Method | Steps | Nominal | Shifted |")
    res = cli.invoke(app, ["--protocol", str(proto), "table", "--results", "runs"])
    assert res.exit_code == 0, res.output
    rows = [ln.split("|")[1].strip() for ln in res.output.splitlines() if ln.startswith("| ") and "Method" not in ln]
    assert rows == ["random", "expert (privileged)"]  # the protocol's rows, in its order
    res = cli.invoke(app, ["--protocol", str(proto), "report", "--results", "runs", "--out", "pages"])
    assert res.exit_code == 0, res.output
    page = (tmp_path / "pages" / f"{TASK}.md").read_text()
    assert f"`sfbench --protocol {proto} report --results runs`" in page
    assert "## Lab table" in page and "| Nominal | Shifted |" in page and "## Main table" not in page
    assert "`expert` vs `random` on the same episodes" in page
    assert "## What each condition costs (paired, against level0)" in page
    assert f"| {TASK} | 100 [21-100] n=1 |" in (tmp_path / "pages" / "summary.md").read_text()


def test_the_paper_protocol_is_the_default_and_owns_what_the_core_used_to_name():
    proto = current()
    assert proto.name == "slotflow_paper" and proto.default_condition == "level0"
    assert proto.comparisons == (("slotflow", "a2a"), ("a2a", "a2a_blind")) and proto.latency_baseline == "a2a"
    assert [k for k, _ in proto.report] == ["main", "displacement"] and proto.level(2) == "level2"
    # per-policy overrides are checked against the policy's own config, never skipped
    cls = POLICIES.get("fm_dit")
    assert proto.policy_overrides("test", "fm_dit", set(cls.config_cls.__dataclass_fields__))["dit_dim"] == 32
    bad = replace(proto, overrides={"quick": {"fm_dit": {"anchor_gain": 1.0}}})
    with pytest.raises(SfbenchError, match="sets anchor_gain for policy 'fm_dit' at profile 'quick'"):
        bad.policy_overrides("quick", "fm_dit", set(cls.config_cls.__dataclass_fields__))


@pytest.mark.parametrize("text, message", [
    ("[protocol]\nname = 'x'", "needs 'default_condition'"),
    ("x = 1", "no \\[protocol\\] table"),
    ("[protocol]\nname='x'\ndefault_condition='level9'\nconditions=['level0']\npolicies=['random']",
     "default_condition 'level9' is not one of its conditions"),
    ("[protocol]\nname='x'\ndefault_condition='level0'\nconditions=['level0']\npolicies=['random']\n"
     "report=[['nope', 'T']]", "report names the table 'nope'"),
    ("[protocol]\nname='x'\nbogus=1", "unknown \\[protocol\\] key 'bogus'"),
])
def test_bad_protocol_files_are_one_line(tmp_path, text, message):
    path = tmp_path / "p.toml"
    path.write_text(text)
    with pytest.raises(SfbenchError, match=message):
        load_toml(path)


def test_an_unknown_protocol_is_one_line_and_exit_2(monkeypatch):
    monkeypatch.setenv("SFBENCH_PROTOCOL", "")
    res = CliRunner().invoke(app, ["--protocol", "nope", "list"])
    assert res.exit_code == 2 and "unknown protocol 'nope'" in res.output


def test_a_protocol_files_own_conditions_are_known_to_every_command_run_with_it(tmp_path, monkeypatch):
    """[conditions.X] in the protocol TOML: `list`, `run`, `table` and `expert` know it without
    --conditions-file."""
    proto = tmp_path / "lab.toml"
    proto.write_text(LAB.replace('conditions = ["level0", "level2"]', 'conditions = ["level0", "lab_joints"]')
                     .replace('["level2", "Shifted"]', '["lab_joints", "Joints"]')
                     + '\n[conditions.lab_joints]\ndescription = "joints only"\n'
                       'perturbations = [{name = "init_joints", std = 0.05}]\n')
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("SFBENCH_PROTOCOL", str(proto))
    cli = CliRunner()
    listed = cli.invoke(app, ["--protocol", str(proto), "list"])
    assert listed.exit_code == 0 and "lab_joints" in listed.output, listed.output
    res = cli.invoke(app, ["--protocol", str(proto), "run", "--task", TASK, "--policy", "random",
                           "-c", "lab_joints", "--episodes", "1", "--seeds", "42", "--profile", "test",
                           "--results", "runs"])
    assert res.exit_code == 0, res.output
    table = cli.invoke(app, ["--protocol", str(proto), "table", "--task", TASK, "--results", "runs"])
    assert table.exit_code == 0 and "Joints" in table.output, table.output
    expert = cli.invoke(app, ["--protocol", str(proto), "expert", "--task", TASK, "-c", "lab_joints",
                              "--episodes", "1"])
    assert expert.exit_code == 0, expert.output


def test_a_protocol_declares_a_methods_own_training_budget_and_train_follows_it(tmp_path, monkeypatch):
    """[epochs.PROFILE] policy = N: `train` gives that policy N epochs at that profile (its checkpoint
    says so), the other policies keep the profile's, and --epochs still overrides both."""
    from robustbench_sf.protocol.profiles import get_profile
    from robustbench_sf.train.checkpoint import read_meta
    from robustbench_sf.train.demos import generate_demos

    proto = tmp_path / "lab.toml"
    proto.write_text(LAB + "\n[epochs.test]\nfm_dit = 1\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("SFBENCH_PROTOCOL", str(proto))
    test = get_profile("test")
    assert test.epochs_for("fm_dit") == 1 and test.epochs_for("score_unet") == test.epochs > 1
    assert get_profile("quick").epochs_for("fm_dit") == get_profile("quick").epochs
    generate_demos("pick_cube", 1, tmp_path / "d", image_size=32, progress=False)
    cli = CliRunner()
    for extra, planned in (([], 1), (["--epochs", "2"], 2)):
        out = tmp_path / f"fm_dit_{planned}.safetensors"
        res = cli.invoke(app, ["--protocol", str(proto), "train", "--task", "pick_cube", "--policy", "fm_dit",
                               "--profile", "test", "--data", "d", "--out", str(out), *extra])
        assert res.exit_code == 0, res.output
        train = read_meta(out)["train"]
        assert (train["epochs"], train["epochs_planned"]) == (planned, planned)


def test_a_protocol_records_its_demos_under_a_declared_condition_and_keeps_them_apart(tmp_path, monkeypatch):
    """[demos.PROFILE] task = "condition": `train` without --data records that task's demos under the
    condition into their own directory (never the unperturbed set's), the dataset says so, the arm
    starts where the condition puts it, and a task the table does not name keeps unperturbed demos."""
    from robustbench_sf.protocol.profiles import get_profile
    from robustbench_sf.train.checkpoint import read_meta
    from robustbench_sf.train.data import DemoDataset
    from robustbench_sf.train.training import default_demo_dir

    proto = tmp_path / "lab.toml"
    proto.write_text(LAB + '\n[epochs.test]\nfm_dit = 1\n\n[demos.test]\npick_cube = "lab_joints"\n'
                     '\n[conditions.lab_joints]\ndescription = "joints only"\n'
                     'perturbations = [{name = "init_joints", std = 0.1}]\n')
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("SFBENCH_PROTOCOL", str(proto))
    test = get_profile("test")
    assert test.demo_condition_for("pick_cube") == "lab_joints" and test.demo_condition_for("push_cube") is None
    assert default_demo_dir("pick_cube", "test").name == "pick_cube_test_lab_joints"
    assert default_demo_dir("push_cube", "test").name == "push_cube_test"
    res = CliRunner().invoke(app, ["--protocol", str(proto), "train", "--task", "pick_cube", "--policy", "fm_dit",
                                   "--profile", "test", "--out", "fm.safetensors"])
    assert res.exit_code == 0, res.output
    data = tmp_path / "data" / "demos" / "pick_cube_test_lab_joints"
    moved = DemoDataset(data)
    assert moved.meta["condition"]["name"] == "lab_joints"
    assert read_meta(tmp_path / "fm.safetensors")["train"]["dataset"] == str(Path("data/demos") / data.name)
    monkeypatch.delenv("SFBENCH_PROTOCOL")
    from robustbench_sf.train.demos import generate_demos
    plain = DemoDataset(generate_demos("pick_cube", 1, tmp_path / "plain", image_size=32, progress=False)["path"])
    assert "condition" not in plain.meta
    assert np.abs(plain.episode(0).states[0][:3] - moved.episode(0).states[0][:3]).max() > 0.005  # m
    np.testing.assert_allclose(plain.episode(0).object_poses[0], moved.episode(0).object_poses[0])  # same scene


def test_the_plugin_guides_protocol_file_loads_as_it_reads(tmp_path):
    """docs/plugins.md's protocol TOML, pasted into a file: every section it shows is taken."""
    import re

    guide = (Path(__file__).resolve().parents[1] / "docs" / "plugins.md").read_text()
    block = next(b for b in re.findall(r"```toml\n(.*?)```", guide, re.S) if "[protocol]" in b)
    (tmp_path / "lab.toml").write_text(block)
    proto = load_toml(tmp_path / "lab.toml")
    assert proto.name == "lab" and proto.tables["lab"].rows == ("random", "expert")
    assert proto.policy_epochs == {"quick": {"fm_dit": 30}}
    assert proto.demo_conditions == {"quick": {"push_cube": "lab_joints"}}
    assert proto.overrides["quick"]["a2a"] == {"feat_dim": 64} and proto.conditions_file


@pytest.mark.parametrize("name, demo_condition", [("slotflow_paper_joint_spread", "joints"),
                                                   ("slotflow_paper_recovery", "displace_10cm")])
def test_a_shipped_variant_is_never_the_default_and_keeps_its_demos_and_checkpoints_apart(monkeypatch, name,
                                                                                         demo_condition):
    """Each shipped variant: the paper's conditions, methods and budgets, every task's demos recorded
    under one condition; chosen only by name, its demo sets, checkpoints and store named apart."""
    from robustbench_sf.protocol.definition import default_results, get
    from robustbench_sf.train.training import default_checkpoint, default_demo_dir

    monkeypatch.delenv("SFBENCH_PROTOCOL", raising=False)
    paper = get()
    assert paper.name == "slotflow_paper" and paper.variant_of is None and not paper.demo_conditions
    paths = (default_demo_dir("push_cube", "quick"), default_checkpoint("push_cube", "a2a", "quick"))
    assert paths == (Path("data/demos/push_cube_quick"), Path("checkpoints/push_cube/a2a_quick.safetensors"))
    variant = get(name)
    assert variant.variant_of == paper.name
    assert variant.demo_conditions["quick"] == {t: demo_condition for t in ("close_box", "pick_cube", "push_cube")}
    listed = CliRunner().invoke(app, ["list"])
    assert listed.exit_code == 0 and name in listed.output, listed.output
    assert (variant.conditions, variant.policies, variant.tables, variant.overrides, variant.task_demos) == (
        paper.conditions, paper.policies, paper.tables, paper.overrides, paper.task_demos)
    monkeypatch.setenv("SFBENCH_PROTOCOL", variant.name)
    assert default_demo_dir("push_cube", "quick") == Path(f"data/demos/push_cube_quick_{demo_condition}")
    assert default_demo_dir("pick_cube", "quick") == Path(f"data/demos/pick_cube_quick_n100_{demo_condition}")
    assert default_checkpoint("push_cube", "a2a", "quick") == Path(
        f"checkpoints/push_cube/a2a_quick_{name}.safetensors")
    assert default_results() == Path(f"results/runs_{name}")
    monkeypatch.delenv("SFBENCH_PROTOCOL")
    assert default_results() == Path("results/runs")
