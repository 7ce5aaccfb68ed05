"""Table layouts are registered data: the paper's come with its protocol (`sfbench.protocols`),
a user's come from the conditions TOML, and `sfbench table` lays out either."""
import pandas as pd
import pytest
from typer.testing import CliRunner

from robustbench_sf.analysis.render import to_markdown
from robustbench_sf.analysis.tables import build_table, latency_table
from robustbench_sf.cli import app
from robustbench_sf.errors import SfbenchError
from robustbench_sf.protocol.definition import builtin_layouts, get_layout
from robustbench_sf.protocol.table_layouts import load_toml

TOML = """
[conditions.far]
description = "target translated up to 10 cm"
perturbations = [{name = "translation", max_offset = 0.10}]

[tables.lab]
description = "my lab's table"
columns = [["level0", "Nominal"], "far"]
"""


def frame(rates: dict) -> pd.DataFrame:
    rows = []
    for (policy, condition), successes in rates.items():
        rows += [{"task": "pick_cube", "policy": policy, "condition": condition, "seed": 42, "episode": i,
                  "success": bool(s), "failure": "", "infer_ms_mean": 2.0 if policy == "a2a" else 6.0,
                  "infer_ms_p90": 3.0} for i, s in enumerate(successes)]
    return pd.DataFrame(rows)


def test_the_paper_layouts_come_with_its_protocol_and_list_their_rows_as_data():
    layouts = builtin_layouts()
    assert {"main", "displacement", "ablation", "controlled", "latency"} <= set(layouts)
    assert [c for c, _ in layouts["main"].columns] == ["level0", "level1", "level2", "level3", "pos"]
    assert layouts["ablation"].rows[:3] == ("a2a", "slotflow_semantic_only", "slotflow") and layouts["ablation"].traits
    assert layouts["latency"].measure == "latency" and layouts["latency"].baseline == "a2a"
    tab = build_table(frame({("slotflow", "level1"): [1], ("a2a", "level1"): [0], ("vita", "level1"): [1]}),
                      "pick_cube", "controlled")
    assert [r[0] for r in tab["rows"]] == ["a2a", "slotflow"]  # the layout's order; vita is no row of it


def test_a_toml_layout_tables_its_own_conditions(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(TOML)
    layout = get_layout("lab", path)
    assert layout.columns == (("level0", "Nominal"), ("far", "far"))
    tab = build_table(frame({("a2a", "far"): [1, 0], ("a2a", "level0"): [1, 1], ("a2a", "pos"): [0]}),
                      "pick_cube", "lab", conditions_file=str(path))
    assert tab["columns"] == ["Nominal", "far"] and tab["not_shown"] == ["pos"]
    assert "| Method | Steps | Nominal | far |" in to_markdown(tab)
    assert [c.rate for c in tab["rows"][0][2]] == [1.0, 0.5]


@pytest.mark.parametrize("toml, message", [
    ('[tables.main]\ncolumns = ["level0"]', "redefines a built-in table"),
    ('[tables.all]\ncolumns = ["level0"]', "redefines a built-in table"),
    ('[tables.x]\ncolumns = []', "non-empty list"),
    ('[tables.x]\ncolumns = [3]', "must be a condition name"),
    ('[tables.x]\ncolumns = ["level0"]\nrows = "some"', "rows must be \"all\" or"),
    ('[tables.x]\ncolumns = ["level0"]\nrows = []', "rows must be \"all\" or"),
    ('[tables.x]\ncolums = ["level0"]', "must be a table with keys"),
])
def test_bad_toml_layouts_are_one_line(tmp_path, toml, message):
    path = tmp_path / "c.toml"
    path.write_text(toml)
    with pytest.raises(SfbenchError, match=message):
        load_toml(path, builtin_layouts())


def test_the_latency_baseline_is_the_layouts_and_unknown_kinds_list_the_valid_ones():
    tab = latency_table(frame({("a2a", "level0"): [1], ("vita", "level0"): [1]}), "pick_cube")
    assert tab["baseline"] == "a2a" and {r[0]: round(r[4], 2) for r in tab["rows"]} == {"a2a": 1.0, "vita": 3.0}
    with pytest.raises(SfbenchError, match="unknown table kind 'nope'; valid: .*main.*all"):
        build_table(frame({("a2a", "level0"): [1]}), "pick_cube", "nope")
    with pytest.raises(SfbenchError, match="is a latency table"):
        build_table(frame({("a2a", "level0"): [1]}), "pick_cube", "latency")


def test_sfbench_table_uses_a_toml_layout_and_names_conditions_it_leaves_out(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(TOML)
    results = tmp_path / "runs"
    cli = CliRunner()
    common = ["--task", "pick_cube", "--profile", "test", "--seeds", "42", "--episodes", "1", "--results",
              str(results), "--conditions-file", str(path), "--policy", "random"]
    assert cli.invoke(app, ["run", *common, "-c", "far", "-c", "pos"]).exit_code == 0
    res = cli.invoke(app, ["table", "--results", str(results), "--conditions-file", str(path), "--kind", "lab"])
    assert res.exit_code == 0, res.output
    assert "| Nominal | far |" in res.output and "| random | " in res.output
    assert "not in this table: pos" in res.output
    res = cli.invoke(app, ["table", "--results", str(results), "--conditions-file", str(path), "--kind", "all"])
    assert res.exit_code == 0 and "| Pos Pert. | far |" in res.output, res.output
