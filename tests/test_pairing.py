"""A new policy goes into the reference table, paired only on the scene keys whose fingerprints
match; a changed placement is told in one line and paired nowhere; the shipped reference scenes are
reproduced on this machine (the expert on a few shipped keys gives every fingerprint equal)."""
import json
from pathlib import Path

import pandas as pd
import pytest
from short_tasks import SOLVABLE_TASK as TASK
from typer.testing import CliRunner

from robustbench_sf.analysis.reference import compact
from robustbench_sf.cli import app
from robustbench_sf.run.runner import RunSpec, run
from robustbench_sf.tasks.env import SfEnv
from robustbench_sf.train.demos import make_perturbations  # noqa: F401  (perturbation registry loaded)

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "results" / "reference"


def _run(results, policies, conditions=("level0", "level2")):
    """pick_cube cut to 100 steps (the expert still lifts the cube): pairing is not about the horizon."""
    spec = RunSpec(TASK, conditions, policies, seeds=(42,), episodes=3, profile="test", results=str(results))
    run(spec, workers=1, progress=False, isolate=False)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    base = tmp_path_factory.mktemp("pair")
    _run(base / "runs", ("expert",))
    compact(base / "runs", base / "reference")
    return base / "reference"


def test_a_new_policy_is_paired_with_every_reference_row(reference, tmp_path):
    _run(tmp_path / "mine", ("random",))
    res = CliRunner().invoke(app, ["table", "--task", TASK, "--results", str(tmp_path / "mine"),
                                   "--reference", str(reference)])
    assert res.exit_code == 0, res.output
    assert "| random |" in res.output and "| expert (privileged) |" in res.output
    assert "scene fingerprints: 6 of 6 keys match the reference" in res.output
    assert "| random | expert (privileged) | level0 | 3 | 0 % | 100 % | 0 | 3 | -100" in res.output


def test_a_changed_placement_is_refused_pairing_in_one_line(reference, tmp_path, monkeypatch):
    original = SfEnv.reset

    def shifted(self, rng, arm_qpos=None):  # placement code changed by 1 cm, same task config
        original(self, rng, arm_qpos)
        pose = self.body_pose(self.task.target_object)
        self.set_object_pose(self.task.target_object, pose[:3] + [0.01, 0.0, 0.0], pose[3:])
        return self.observe()

    monkeypatch.setattr(SfEnv, "reset", shifted)
    _run(tmp_path / "mine", ("random",))
    monkeypatch.undo()
    res = CliRunner().invoke(app, ["table", "--task", TASK, "--results", str(tmp_path / "mine"),
                                   "--reference", str(reference)])
    assert res.exit_code == 0, res.output
    line = next(ln for ln in res.output.splitlines() if ln.startswith("scene fingerprints"))
    assert line.startswith("scene fingerprints: 0 of 6 keys match the reference")
    assert "the scenes themselves differ" in line and "only matched keys are paired" in line
    assert "| random | expert" not in res.output  # nothing paired


def test_a_policy_already_in_the_reference_is_not_a_new_row(reference):
    res = CliRunner().invoke(app, ["table", "--task", TASK, "--results", str(reference),
                                   "--reference", str(reference)])
    assert res.exit_code == 2 and "already a reference row with the same checkpoint" in res.output


@pytest.mark.skipif(not (SHIPPED / "manifest.json").exists(), reason="no shipped reference store yet")
def test_the_expert_reproduces_the_shipped_scene_fingerprints_on_this_machine():
    """What CI's machine is: a second machine. A few shipped keys of every task and condition."""
    from robustbench_sf.policies.base import ExpertPolicy
    from robustbench_sf.protocol.conditions import get_condition
    from robustbench_sf.rollout.episode import Rollout
    from robustbench_sf.rollout.seeding import EpisodeStreams
    from robustbench_sf.train.demos import make_task

    tasks = json.loads((SHIPPED / "manifest.json").read_text())["tasks"]
    checked = 0
    for task in sorted(tasks):
        frame = pd.read_parquet(SHIPPED / f"{task}.parquet").dropna(subset=["scene_fingerprint"])
        env = make_task(task, image_size=32).make_env()
        for condition, g in frame.groupby("condition"):
            perturbations = get_condition(condition).build()
            for _, row in g.drop_duplicates(["seed", "episode"]).head(2).iterrows():
                rollout = Rollout(env, ExpertPolicy(), EpisodeStreams(int(row["seed"]), task, condition,
                                                                      int(row["episode"])), perturbations)
                rollout.start()
                assert rollout.scene_fp == row["scene_fingerprint"], (task, condition, row["seed"], row["episode"])
                rollout.episode.end()
                checked += 1
        env.close()
    assert checked >= 2


def test_the_reference_table_comes_in_every_format_with_holm_and_your_rows_steps(reference, tmp_path):
    """LaTeX (best marked), CSV and JSON as well as Markdown; Holm's p over every comparison printed;
    a policy of yours that is also a reference row is renamed -yours, said so, with its own steps."""
    from robustbench_sf.protocol.profiles import get_profile
    from robustbench_sf.registry import POLICIES
    from robustbench_sf.train.checkpoint import save_policy
    cls = POLICIES.get("fm_dit")
    ckpt = tmp_path / "fm.safetensors"
    save_policy(cls(**{**get_profile("test").policy_overrides(cls), "steps": 3}), ckpt,
                train_meta={"task": TASK, "image_size": 32})
    spec = RunSpec(TASK, ("level0",), ("random", "fm_dit"), seeds=(42,), episodes=3, profile="test",
                   checkpoints={"fm_dit": str(ckpt)}, results=str(tmp_path / "mine"))
    run(spec, workers=1, progress=False, isolate=False)
    args = ["table", "--task", TASK, "--results", str(tmp_path / "mine"), "--reference", str(reference)]
    md = CliRunner().invoke(app, args)
    assert md.exit_code == 0 and "| Holm p |" in md.output, md.output
    assert "| fm_dit | 3 |" in md.output  # the steps of your checkpoint, not "?"
    latex = CliRunner().invoke(app, args + ["--format", "latex"])
    assert latex.exit_code == 0 and "\\begin{tabular}" in latex.output and "Holm $p$" in latex.output
    csv = CliRunner().invoke(app, args + ["--format", "csv"])
    assert csv.exit_code == 0 and "new,reference,condition,pairs" in csv.output
    doc = json.loads(CliRunner().invoke(app, args + ["--format", "json"]).output)
    assert doc["fingerprints"]["matched"] > 0 and all("holm_p" in r for r in doc["comparisons"])
