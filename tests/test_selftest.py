"""sfbench selftest: a built-in perturbation passes every check; one that changes more than it
declares fails in one line with the reason and a non-zero exit."""
from typer.testing import CliRunner

from robustbench_sf.cli import app


def test_translation_passes_its_selftest():
    res = CliRunner().invoke(app, ["selftest", "--perturbation", "translation", "--task", "pick_cube",
                                   "--episodes", "2"])
    assert res.exit_code == 0, res.output
    assert res.output.count("ok   translation") == 4 and "identity (max_offset=0.0) equals level 0: 2/2" in res.output


def test_a_perturbation_that_moves_what_it_does_not_declare_fails_in_one_line():
    res = CliRunner().invoke(app, ["selftest", "--perturbation", "faulty_perturbations:SneakyTint", "--task",
                                   "pick_cube", "--episodes", "2"])
    assert res.exit_code == 1
    last = res.output.strip().splitlines()[-1]
    assert last.startswith("error: selftest failed:") and "changes only what it declares (image)" in last
    assert "also changed: target" in last
