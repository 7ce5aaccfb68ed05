"""A table row says what its checkpoint was, not what the policy class's defaults are today: its
steps come from the checkpoint header's config, noted beside the records (or in a reference
manifest), even when the class later changes or is gone."""
from typer.testing import CliRunner

from robustbench_sf.cli import app
from robustbench_sf.protocol.profiles import get_profile
from robustbench_sf.registry import POLICIES
from robustbench_sf.run.runner import RunSpec, run
from robustbench_sf.store.results import ResultsStore
from robustbench_sf.train.checkpoint import save_policy


def test_a_rows_steps_come_from_its_checkpoint_not_from_the_class(tmp_path, monkeypatch):
    cls = POLICIES.get("fm_dit")
    assert cls.summary()["steps"] == 10  # the class default
    path = save_policy(cls(**{**get_profile("test").policy_overrides(cls), "steps": 3}), tmp_path / "fm3.safetensors",
                       train_meta={"task": "pick_cube"})
    run(RunSpec("pick_cube", ("level0",), ("fm_dit",), (42,), 1, "test", checkpoints={"fm_dit": str(path)},
                results=str(tmp_path / "runs")), progress=False, isolate=False)
    assert len(ResultsStore(tmp_path / "runs").noted_configs()) == 1
    res = CliRunner().invoke(app, ["table", "--task", "pick_cube", "--results", str(tmp_path / "runs")])
    assert res.exit_code == 0 and "| fm_dit | 3 |" in res.output, res.output
    # the class's default changes (a new release): the stored row still says 3
    monkeypatch.setattr(cls, "summary", classmethod(lambda c, config=None: {"steps": 99 if config is None else
                                                                             config["steps"]}))
    res = CliRunner().invoke(app, ["table", "--task", "pick_cube", "--results", str(tmp_path / "runs")])
    assert "| fm_dit | 3 |" in res.output, res.output
