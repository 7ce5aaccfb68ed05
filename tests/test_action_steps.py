"""`--action-steps POLICY=N`: an evaluation setting that makes a policy execute N actions of each
predicted chunk before it re-plans; its records are keyed apart (`:action_steps_N` on the
checkpoint id), so they never pool with the policy's own setting, and bad values are one line."""
import pytest
from faulty_policies import CountingPolicy
from short_tasks import SHORT_TASK
from typer.testing import CliRunner

from robustbench_sf.cli import app
from robustbench_sf.errors import SfbenchError
from robustbench_sf.run.runner import RunSpec, plan, run
from robustbench_sf.store.results import ResultsStore

POLICY = "faulty_policies:CountingPolicy"


def _run(store, **kw):
    spec = RunSpec(SHORT_TASK, ("level0",), (POLICY,), seeds=(42,), episodes=1, profile="test", results=str(store),
                   **kw)
    CountingPolicy.calls = 0
    run(spec, workers=1, progress=False, isolate=False)
    return CountingPolicy.calls


def test_a_policy_replans_every_n_actions_and_its_records_are_keyed_apart(tmp_path):
    own = _run(tmp_path)  # 40 steps, chunks of 8 executed whole
    every_two = _run(tmp_path, action_steps={POLICY: 2})
    assert (own, every_two) == (5, 20)
    frame = ResultsStore(tmp_path).read().set_index("checkpoint")
    assert sorted(frame.index) == ["none", "none:action_steps_2"]  # two records, neither replaced the other
    assert frame.loc["none", "steps"] == frame.loc["none:action_steps_2", "steps"] == 40
    assert frame.loc["none", "actions_digest"] != frame.loc["none:action_steps_2", "actions_digest"]
    assert _run(tmp_path, action_steps={POLICY: 2}) == 0  # stored: resumes like any run
    assert _run(tmp_path, action_steps={POLICY: 8}) == 5  # its own value, keyed as a setting still
    assert "none:action_steps_8" in set(ResultsStore(tmp_path).read()["checkpoint"])


@pytest.mark.parametrize("steps, message", [(0, "executes 1 to 8 of each"), (9, "predicts chunks of 8 actions"),
                                            (True, "executes 1 to 8")])
def test_an_action_count_outside_the_chunk_is_refused_in_one_line(tmp_path, steps, message):
    spec = RunSpec(SHORT_TASK, ("level0",), (POLICY,), seeds=(42,), episodes=1, profile="test",
                   results=str(tmp_path), action_steps={POLICY: steps})
    with pytest.raises(SfbenchError, match=message):
        plan(spec)


def test_the_cli_takes_policy_equals_n_and_refuses_a_policy_it_does_not_run(tmp_path):
    base = ["run", "--task", SHORT_TASK, "--policy", "random", "-c", "level0", "--seeds", "42", "--episodes", "1",
            "--profile", "test", "--results", str(tmp_path)]
    res = CliRunner().invoke(app, base + ["--action-steps", "a2a=4"])
    assert res.exit_code == 2 and "--action-steps names a2a, which this run does not evaluate" in res.output
    res = CliRunner().invoke(app, base + ["--action-steps", "random=four"])
    assert res.exit_code == 2 and "N must be a whole number" in res.output
    res = CliRunner().invoke(app, base + ["--action-steps", "random=4"])
    assert res.exit_code == 0, res.output
    assert set(ResultsStore(tmp_path).read()["checkpoint"]) == {"none:action_steps_4"}


def test_a_trained_checkpoint_is_checked_against_its_own_chunk_and_compacts_with_its_file(tmp_path):
    import json

    from robustbench_sf.analysis.reference import compact
    from robustbench_sf.protocol.profiles import get_profile
    from robustbench_sf.registry import POLICIES
    from robustbench_sf.train.checkpoint import check_header, file_hash, save_policy

    cls = POLICIES.get("fm_dit")
    ckpt = save_policy(cls(**get_profile("test").policy_overrides(cls)), tmp_path / "ckpt" / "fm.safetensors",
                       train_meta={"task": SHORT_TASK})
    horizon = check_header(ckpt)[1].horizon

    def spec(steps):
        return RunSpec(SHORT_TASK, ("level0",), ("fm_dit",), seeds=(42,), episodes=1, profile="test",
                       checkpoints={"fm_dit": str(ckpt)}, results=str(tmp_path / "runs"),
                       action_steps={"fm_dit": steps})
    with pytest.raises(SfbenchError, match=f"predicts chunks of {horizon} actions"):
        plan(spec(horizon + 1))
    run(spec(horizon // 2), workers=1, progress=False, isolate=False)
    compact(tmp_path / "runs", tmp_path / "ref", checkpoint_dirs=[tmp_path / "ckpt"])
    row = json.loads((tmp_path / "ref" / "manifest.json").read_text())["tasks"][SHORT_TASK]["policies"]["fm_dit"]
    assert row["checkpoint"] == f"{file_hash(ckpt)}:action_steps_{horizon // 2}"
    assert row.get("checkpoint_file", "found") is not None and row["config"]  # found under its file hash: its
    # training details come with the row
