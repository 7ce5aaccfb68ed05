"""sfbench sweep: one keyed condition per dose, a table and a plot; dose 0 is level 0 episode by
episode (identity + common random numbers); bad parameters fail in one line."""
from typer.testing import CliRunner

from robustbench_sf.cli import app
from robustbench_sf.protocol.conditions import read_current
from robustbench_sf.run.runner import RunSpec, run
from robustbench_sf.tools.sweep import parse_values


def test_sweep_writes_conditions_table_and_plot_and_dose_zero_is_level0(tmp_path):
    store = tmp_path / "runs"
    res = CliRunner().invoke(app, ["sweep", "--task", "pick_cube", "--policy", "expert", "--perturbation",
                                   "translation", "--param", "max_offset", "--values", "0,0.1", "--seeds", "42",
                                   "--episodes", "2", "--profile", "test", "--results", str(store)])
    assert res.exit_code == 0, res.output
    assert "| expert | " in res.output and "max_offset = 0.1" in res.output
    assert "- expert: " in res.output and "[95 %: " in res.output  # where its success halves, or that it does not
    assert (tmp_path / "sweeps" / "pick_cube_translation_max_offset.png").stat().st_size > 1000
    page = (tmp_path / "sweeps" / "pick_cube_translation_max_offset.md").read_text()
    again = page.split("Generated from the stored records by `")[1].split("`")[0]
    assert again.startswith("sfbench sweep --task pick_cube --policy expert") and "--no-run" in again
    # --no-run tables what is stored, runs nothing, and regenerates the same page
    (tmp_path / "sweeps" / "pick_cube_translation_max_offset.md").unlink()
    res = CliRunner().invoke(app, again.split()[1:] + ["--profile", "test"])
    assert res.exit_code == 0 and "0 episodes run" in res.output, res.output
    assert (tmp_path / "sweeps" / "pick_cube_translation_max_offset.md").read_text() == page
    toml = store / ".sweeps" / "translation-max_offset.toml"
    run(RunSpec("pick_cube", ("level0",), ("expert",), seeds=(42,), episodes=2, profile="test", results=str(store)),
        progress=False, isolate=False)
    frame, _ = read_current(store, toml)
    digests = {c: list(g.sort_values("episode")["actions_digest"]) for c, g in frame.groupby("condition")}
    assert digests["translation-max_offset-0"] == digests["level0"]
    assert digests["translation-max_offset-0.1"] != digests["level0"]


def test_sweep_refuses_a_parameter_the_perturbation_does_not_have(tmp_path):
    res = CliRunner().invoke(app, ["sweep", "--policy", "expert", "--perturbation", "translation", "--param",
                                   "nope", "--values", "0,1", "--results", str(tmp_path)])
    assert res.exit_code == 2 and "has no parameter 'nope'" in res.output
    res = CliRunner().invoke(app, ["sweep", "--policy", "expert", "--perturbation", "translation", "--param",
                                   "max_offset", "--values", "0,9", "--results", str(tmp_path)])
    assert res.exit_code == 2 and "outside" in res.output


def test_values_take_lists_and_ranges():
    assert parse_values("0:0.15:6") == [0.0, 0.03, 0.06, 0.09, 0.12, 0.15]
    assert parse_values("0.1,0,0.1") == [0.0, 0.1]
