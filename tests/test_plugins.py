"""Plugins from outside the repo: the example package, installed like a user would, runs end to end;
broken, clashing and misbehaving plugins are each one clear line."""
import importlib.metadata as md
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from short_tasks import SHORT_TASK

from robustbench_sf.errors import SfbenchError
from robustbench_sf.registry import Registry

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "sfbench_example_plugin"


def sfbench(*args, cwd=ROOT):
    tests = str(Path(__file__).parent)  # the short task's entry point (tests/short_tasks.py)
    env = {**os.environ, "COLUMNS": "200", "PYTHONPATH": os.pathsep.join([tests, os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "robustbench_sf.cli", *args], capture_output=True, text=True,
                          cwd=cwd, env=env)


@pytest.fixture(scope="module")
def installed():
    try:
        md.distribution("sfbench-example-plugin")
    except md.PackageNotFoundError:
        subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "-e",
                        str(EXAMPLE)], check=True, capture_output=True)
    return True


def test_example_plugin_runs_through_run_and_table(installed, tmp_path):
    ckpt = tmp_path / "reacher.json"
    ckpt.write_text(json.dumps({"step": 0.005}))
    results = str(tmp_path / "runs")
    common = ["--task", SHORT_TASK, "--seeds", "42", "--episodes", "1", "--profile", "test", "--results", results,
              "--conditions-file", str(ROOT / "examples" / "conditions.toml"), "-c", "level0", "-c", "camera"]
    res = sfbench("run", "--policy", "example_reacher", "--checkpoint", str(ckpt), *common)
    assert res.returncode == 0, res.stderr
    res = sfbench("run", "--policy", "random", *common)
    assert res.returncode == 0, res.stderr
    res = sfbench("table", "--task", SHORT_TASK, "--results", results)
    assert res.returncode == 0, res.stderr
    assert "| example_reacher |" in res.stdout and "| random |" in res.stdout
    listing = sfbench("list").stdout
    assert "example_reacher" in listing and "camera_shift" in listing


def test_example_task_plugin_runs_its_expert_and_tables(installed, tmp_path):
    """The example package's `reach_ball` task (entry point `sfbench.tasks`) runs under the paper's
    conditions, its privileged expert solves it and a random policy does not."""
    results = str(tmp_path / "runs")
    common = ["--task", "reach_ball", "--seeds", "42", "--episodes", "2", "--profile", "test", "--results", results,
              "-c", "level0", "-c", "pos"]
    for policy in ("expert", "random"):
        res = sfbench("run", "--policy", policy, *common)
        assert res.returncode == 0, res.stderr
    res = sfbench("table", "--results", results, "--format", "csv", "--kind", "all")
    assert res.returncode == 0, res.stderr
    rows = {r.split(",")[0]: r.split(",") for r in res.stdout.splitlines() if r.startswith(("expert", "random"))}
    assert rows["expert (privileged)"][2] == rows["expert (privileged)"][7] == "1.0000"  # level0, pos
    assert rows["random"][2] == "0.0000"
    assert "reach_ball" in sfbench("list").stdout
    listed = subprocess.run([sys.executable, "-c", "import json; from robustbench_sf.registry import TASKS; "
                             "print(json.dumps([TASKS.names(), TASKS.builtin_names()]))"],
                            capture_output=True, text=True)
    every, builtin = json.loads(listed.stdout)
    assert "reach_ball" in every and "reach_ball" not in builtin  # reproduce --all-tasks: the paper's three


def test_module_path_policy_without_registration(tmp_path):
    res = sfbench("run", "--task", SHORT_TASK, "--policy", "sfbench_example.policy:ReacherAdapter", "--seeds", "42",
                  "--episodes", "1", "--profile", "test", "--results", str(tmp_path))
    assert res.returncode == 0, res.stderr
    res = sfbench("run", "--task", "pick_cube", "--policy", "no_such_pkg:Policy", "--episodes", "1",
                  "--results", str(tmp_path))
    assert res.returncode == 2 and "could not be imported" in res.stderr and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def fake_registry(monkeypatch, eps):
    import robustbench_sf.registry as registry
    monkeypatch.setattr(registry, "entry_points", lambda group: [e for e in eps if e.group == group])
    return Registry("policy", group="sfbench.policies")


def test_broken_plugin_is_one_line_and_others_still_load(monkeypatch):
    reg = fake_registry(monkeypatch, [
        md.EntryPoint("broken", "no_such_module_xyz:Thing", "sfbench.policies"),
        md.EntryPoint("random", "robustbench_sf.policies.base:RandomPolicy", "sfbench.policies")])
    with pytest.raises(SfbenchError, match="policy plugin 'broken' .* failed to load"):
        reg.get("broken")
    assert [n for n, _ in reg.items()] == ["random"]
    assert "broken" in reg.load_errors


def test_name_clash_names_both(monkeypatch):
    reg = fake_registry(monkeypatch, [
        md.EntryPoint("random", "robustbench_sf.policies.base:RandomPolicy", "sfbench.policies"),
        md.EntryPoint("random", "mypkg.policies:Mine", "sfbench.policies")])
    with pytest.raises(SfbenchError, match="name clash: 'random' is provided by "
                                           "robustbench_sf.policies.base:RandomPolicy .* and mypkg.policies:Mine"):
        reg.get("random")


def test_wrong_shape_plugin_policy_is_a_recorded_fault(tmp_path):
    bad = tmp_path / "badpol.py"
    bad.write_text("import numpy as np\nfrom robustbench_sf.policies.base import Policy\n"
                   "class Bad(Policy):\n    name = 'bad'\n    def act(self, window, rng):\n"
                   "        return np.zeros((8, 5), np.float32)\n")
    res = subprocess.run([sys.executable, "-m", "robustbench_sf.cli", "run", "--task", "pick_cube", "--policy",
                          "badpol:Bad", "--seeds", "42", "--episodes", "1", "--profile", "test", "--results",
                          str(tmp_path / "runs")], capture_output=True, text=True, cwd=ROOT,
                         env={**os.environ, "PYTHONPATH": f"{tmp_path}:{ROOT}", "COLUMNS": "200"})
    assert res.returncode == 3, res.stderr  # the documented exit code for recorded faults
    assert "fault x1 bad/level0: bad action shape (8, 5), expected (T_p, 7)" in res.stderr  # keyed by its name
