import pytest

from robustbench_sf.errors import SfbenchError
from robustbench_sf.protocol.conditions import builtin_conditions, get_condition, load_toml

PAPER = ["level0", "level1", "level2", "level3", "pos", "displace_5cm", "displace_10cm", "displace_15cm"]


def test_paper_conditions_exist_and_build():
    from robustbench_sf.protocol.definition import current
    table = builtin_conditions()
    assert list(current().conditions) == PAPER  # the paper's protocol: its eight, in table order
    assert [c for c in table if c in PAPER] == PAPER  # sfbench's own axes are built in beside them
    for cond in table.values():
        cond.build()


def test_levels_add_shifts_progressively():
    names = [[n for n, _ in get_condition(f"level{k}").perturbations] for k in range(4)]
    for k in range(3):
        assert names[k] == names[k + 1][: len(names[k])] and len(names[k + 1]) == len(names[k]) + 1


def test_displacement_distances():
    for cm in (5, 10, 15):
        (name, params), = get_condition(f"displace_{cm}cm").perturbations
        assert name == "displacement" and params["distance"] == pytest.approx(cm / 100)


def test_toml_conditions(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text('[conditions.dim]\ndescription = "dim"\n'
                 'perturbations = [{name = "lighting", intensity_max = 0.5}, {name = "translation"}]\n')
    cond = load_toml(f)["dim"]
    lighting, translation = cond.build()
    assert lighting.intensity_max == 0.5 and translation.max_offset == 0.15
    assert get_condition("dim", f) == cond


def test_bad_conditions_are_clear_errors(tmp_path):
    with pytest.raises(SfbenchError, match="unknown condition 'level9'; valid: .*level0, level1"):
        get_condition("level9")
    f = tmp_path / "c.toml"
    f.write_text('[conditions.x]\nperturbations = [{name = "lighting", brightness = 2}]\n')
    with pytest.raises(SfbenchError, match="bad parameters for 'lighting'"):
        load_toml(f)["x"].build()
    f.write_text('[conditions.x]\nperturbations = [{name = "wobble"}]\n')
    with pytest.raises(SfbenchError, match="unknown perturbation 'wobble'"):
        load_toml(f)["x"].build()
    f.write_text("not toml [")
    with pytest.raises(SfbenchError, match="invalid TOML"):
        load_toml(f)
