"""CLI smoke tests through typer's CliRunner: good input works, bad input is one clear line."""

import re

import pytest
from short_tasks import SHORT_TASK, SOLVABLE_TASK
from typer.testing import CliRunner

from robustbench_sf.cli import app

runner = CliRunner()


def test_list_shows_tasks_and_perturbations():
    res = runner.invoke(app, ["list"])
    assert res.exit_code == 0
    for word in ("close_box", "pick_cube", "push_cube", "translation", "init_joints", "background", "lighting",
                 "displacement", "level3", "displace_15cm"):
        assert word in res.output


@pytest.mark.parametrize("args, message", [
    (["demos", "--task", "nope", "--n", "1"], "unknown task 'nope'"),
    (["demos", "--task", "pick_cube", "--n", "0"], "--n must be positive"),
    (["expert", "--task", "pick_cube", "--episodes", "0"], "--episodes must be positive"),
    (["expert", "--task", "pick_cube", "-p", "wobble", "--episodes", "1"], "unknown perturbation 'wobble'"),
    (["expert", "--task", "pick_cube", "--level", "7"], "unknown condition 'level7'"),
    (["preview", "--task", "pick_cube", "--n", "0"], "--n must be positive"),
    (["run", "--task", "pick_cube", "--policy", "nobody"], "unknown policy 'nobody'"),
    (["train", "--task", "pick_cube", "--policy", "a2a", "--epochs", "0"], "--epochs must be positive"),
    (["train", "--task", "pick_cube", "--policy", "random"], "not trainable"),
    (["train", "--task", "pick_cube", "--profile", "huge"], "unknown profile 'huge'"),
    (["run", "--task", "nope", "--policy", "random"], "unknown task 'nope'"),
    (["run", "--task", "pick_cube", "--policy", "random", "--episodes", "0"], "--episodes must be positive"),
    (["run", "--task", "pick_cube", "--policy", "random", "--seeds", "a,b"], "--seeds must be comma-separated"),
    (["run", "--task", "pick_cube", "--policy", "random", "-c", "level9"], "unknown condition 'level9'"),
    (["run", "--task", "pick_cube", "--policy", "a2a", "--checkpoint", "/no.safetensors"], "no checkpoint for 'a2a'"),
    (["table", "--task", "pick_cube", "--kind", "weird", "--results", "tests"], "unknown table kind 'weird'"),
])
def test_bad_input_is_one_line_and_nonzero(args, message):
    res = runner.invoke(app, args)
    assert res.exit_code == 2
    assert message in res.output
    assert "Traceback" not in res.output
    assert len(res.output.strip().splitlines()) == 1


def test_expert_command_reports_success(tmp_path):
    for name, n in (("pick.gif", 2), ("pick.mp4", 1)):  # written under the name asked for
        res = runner.invoke(app, ["expert", "--task", "pick_cube", "--episodes", str(n),
                                  "--video", str(tmp_path / name)])
        assert res.exit_code == 0, res.output
        assert f"expert success {n}/{n}" in res.output and "(success)" in res.output
        assert (tmp_path / name).stat().st_size > 1000


def test_preview_writes_a_grid(tmp_path):
    res = runner.invoke(app, ["preview", "--task", "pick_cube", "--condition", "displace_5cm", "--n", "2",
                              "--out", str(tmp_path / "p.png")])
    assert res.exit_code == 0, res.output
    from PIL import Image
    w, h = Image.open(tmp_path / "p.png").size
    assert w == 4 * 192  # before/after for 2 episodes


def test_train_then_run_end_to_end(tmp_path):
    ckpt = tmp_path / "a2a.safetensors"
    res = runner.invoke(app, ["train", "--task", SOLVABLE_TASK, "--policy", "a2a", "--profile", "test",
                              "--data", str(tmp_path / "demos"), "--out", str(ckpt), "--plot", str(tmp_path / "l.png")])
    assert res.exit_code == 0, res.output
    assert ckpt.exists() and (tmp_path / "l.png").exists()
    res = runner.invoke(app, ["run", "--task", SOLVABLE_TASK, "--policy", "a2a", "--profile", "test", "--seeds", "42",
                              "--checkpoint", str(ckpt), "--episodes", "1", "--results", str(tmp_path / "runs"),
                              "--record", "1"])
    assert res.exit_code == 0, res.output
    assert "1 episodes run" in res.output
    assert len(list((tmp_path / "videos" / SOLVABLE_TASK / "level0").glob("a2a_seed42_ep0_*.mp4"))) == 1


def test_table_on_a_corrupt_store_is_one_line(tmp_path):
    bad = tmp_path / "close_box" / "x.parquet"
    bad.parent.mkdir(parents=True)
    bad.write_bytes(b"garbage")
    res = runner.invoke(app, ["table", "--task", "close_box", "--results", str(tmp_path)])
    assert res.exit_code == 2 and "corrupt results file" in res.output and "x.parquet" in res.output
    assert len(res.output.strip().splitlines()) == 1


def test_run_then_table(tmp_path):
    res = runner.invoke(app, ["run", "--task", SHORT_TASK, "--policy", "random", "--level", "0", "--level", "1",
                              "--seeds", "42", "--episodes", "1", "--profile", "test", "--results", str(tmp_path)])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["table", "--task", SHORT_TASK, "--results", str(tmp_path), "--ci"])
    assert res.exit_code == 0, res.output
    assert "| random | 0 |" in res.output and "n=1" in res.output
    res = runner.invoke(app, ["table", "--task", SHORT_TASK, "--results", str(tmp_path), "--costs"])
    assert res.exit_code == 0 and "| random | level1 | 1 | 0 [" in res.output, res.output
    res = runner.invoke(app, ["table", "--results", str(tmp_path)])  # no --task: every task in the store
    assert res.exit_code == 0, res.output
    assert f"### {SHORT_TASK}" in res.output and "close_box" not in res.output


def test_reproduce_test_profile_end_to_end(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # demos and checkpoints go to the default paths under tmp
    args = ["reproduce", "--task", SOLVABLE_TASK, "--profile", "test", "-c", "level0", "-c", "pos", "--episodes", "1",
            "--policy", "a2a", "--policy", "fm_dit", "--train-jobs", "2"]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    assert (tmp_path / "results" / f"{SOLVABLE_TASK}_test_main.md").exists()
    assert (tmp_path / "results" / f"{SOLVABLE_TASK}_test_success.png").exists()
    text = (tmp_path / "results" / f"{SOLVABLE_TASK}_test_main.md").read_text()
    for name in ("a2a", "fm_dit"):
        assert f"| {name} |" in text
    # the up-front estimate is reported beside what the evaluation took
    found = re.search(rf"evaluate (\d+), {SOLVABLE_TASK}: evaluate \(estimated upper bound\) (\d+)", res.output)
    assert found, res.output
    again = runner.invoke(app, args)  # everything is done: nothing is trained or run again
    assert again.exit_code == 0, again.output
    assert "0 episodes run, 4 already" in again.output and "run 0 episodes" in again.output
    more = runner.invoke(app, args + ["-c", "level2"])  # the estimate counts only what is not stored
    assert more.exit_code == 0, more.output
    assert "train 0 of 2 policies, run 2 episodes (2 policies" in more.output, more.output
    assert "2 episodes run, 4 already" in more.output
    # a checkpoint trained with another config is retrained by train(); the estimate says so too
    from dataclasses import replace

    import robustbench_sf.protocol.definition as protocol_mod
    import robustbench_sf.tools.reproduce as reproduce_mod
    from robustbench_sf.run.runner import RunSpec
    proto = protocol_mod.current()
    test = {**proto.overrides["test"], "a2a": {**proto.overrides["test"]["a2a"], "latent_dim": 48}}
    changed = replace(proto, overrides={**proto.overrides, "test": test})
    monkeypatch.setattr(protocol_mod, "current", lambda: changed)
    spec = RunSpec(SOLVABLE_TASK, ("level0",), ("a2a", "fm_dit"), (42,), 1, "test", results="results/runs")
    line, _ = reproduce_mod.eta_line(spec, ["a2a", "fm_dit"], 1, 1, progress=False)
    assert "train 1 of 2 policies" in line, line  # the protocol changed a2a's config, not fm_dit's


def test_reproduce_defaults_are_the_protocol():
    """The six methods and one blind control; --all-tasks means the three tasks sfbench ships."""
    from robustbench_sf.registry import TASKS
    from robustbench_sf.train.training import protocol_policies
    assert protocol_policies()[:7] == ["a2a", "a2a_blind", "ddpm_dit", "fm_dit", "score_unet", "slotflow", "vita"]
    assert "fm_dit_blind" not in protocol_policies()
    assert TASKS.builtin_names() == ["close_box", "pick_cube", "push_cube"]


def test_run_json_summary_has_every_cell_and_episode(tmp_path):
    import json
    out = tmp_path / "eval_info.json"
    res = runner.invoke(app, ["run", "--task", SHORT_TASK, "--policy", "random", "-c", "level0", "-c", "pos",
                              "--seeds", "42,43", "--episodes", "2", "--profile", "test",
                              "--results", str(tmp_path / "runs"), "--json", str(out)])
    assert res.exit_code == 0, res.output
    doc = json.loads(out.read_text())
    assert doc["task"] == SHORT_TASK and doc["config"]["episodes"] == 2 and "mujoco" in doc["versions"]
    cells = {c["condition"]: c for c in doc["cells"]}
    assert set(cells) == {"level0", "pos"}
    for c in cells.values():
        assert c["n"] == 4 and c["missing"] == 0 and len(c["episodes"]) == 4
        assert c["successes"] == sum(e["success"] for e in c["episodes"])
        lo, hi = c["ci95"]
        assert lo <= c["success"] <= hi


def test_table_kind_all_shows_custom_conditions(tmp_path):
    toml = tmp_path / "c.toml"
    toml.write_text('[conditions.nudge]\nperturbations = [{name = "translation", max_offset = 0.03}]\n')
    res = runner.invoke(app, ["run", "--task", "pick_cube", "--policy", "expert", "-c", "level0", "-c", "nudge",
                              "--seeds", "42", "--episodes", "1", "--profile", "test", "--results", str(tmp_path / "r"),
                              "--conditions-file", str(toml)])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["table", "--task", "pick_cube", "--kind", "all", "--results", str(tmp_path / "r"),
                              "--conditions-file", str(toml)])
    assert res.exit_code == 0, res.output
    assert "| Method | Steps | Level 0 | nudge |" in res.output
    assert "| expert (privileged) | 0 | 100 | 100 |" in res.output


def test_table_json_is_one_document_on_stdout(tmp_path):
    import json
    res = runner.invoke(app, ["run", "--task", "pick_cube", "--policy", "expert", "--seeds", "42", "--episodes", "1",
                              "--profile", "test", "--results", str(tmp_path)])
    assert res.exit_code == 0, res.output
    one = runner.invoke(app, ["table", "--task", "pick_cube", "--results", str(tmp_path), "--format", "json"])
    assert json.loads(one.stdout)["rows"][0]["cells"]["Level 0"]["n"] == 1
    every = runner.invoke(app, ["table", "--results", str(tmp_path), "--format", "json"])
    assert [t["task"] for t in json.loads(every.stdout)] == ["pick_cube"]


def test_gallery_collects_the_recorded_failures(tmp_path):
    results = tmp_path / "runs"
    res = runner.invoke(app, ["run", "--task", SHORT_TASK, "--policy", "random", "-c", "level0", "--seeds", "42",
                              "--episodes", "2", "--profile", "test", "--results", str(results), "--record", "2"])
    assert res.exit_code == 0, res.output
    videos = sorted((tmp_path / "videos" / SHORT_TASK / "level0").glob("*.mp4"))
    assert len(videos) == 2 and all(v.name.endswith("_failure.mp4") for v in videos)  # random never picks
    res = runner.invoke(app, ["gallery", "--task", SHORT_TASK, "--results", str(results)])
    assert res.exit_code == 0, res.output
    page = (tmp_path / "videos" / SHORT_TASK / "gallery.html").read_text()
    assert page.count("<video") == 2 and "level0" in page
    assert (tmp_path / "videos" / SHORT_TASK / "gallery.png").stat().st_size > 1000
    res = runner.invoke(app, ["gallery", "--task", "close_box", "--results", str(results)])
    assert res.exit_code == 2 and "no recorded failures" in res.output
