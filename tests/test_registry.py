import pytest

from robustbench_sf.errors import SfbenchError
from robustbench_sf.registry import PERTURBATIONS, TASKS, Registry


def test_decorator_returns_what_it_registers():
    reg = Registry("thing")

    @reg.register("a")
    class A:
        pass

    assert reg.get("a") is A
    assert "a" in reg.names()


def test_unknown_name_lists_valid_ones():
    with pytest.raises(SfbenchError, match="unknown task 'nope'; valid: .*close_box"):
        TASKS.get("nope")


def test_name_clash_names_both():
    reg = Registry("thing")

    @reg.register("a")
    class A:
        pass

    with pytest.raises(SfbenchError, match="clash.*A.*B"):
        @reg.register("a")
        class B:
            pass


def test_builtins_come_from_entry_points():
    assert {"close_box", "pick_cube", "push_cube"} <= set(TASKS.names())
    assert {"translation", "init_joints"} <= set(PERTURBATIONS.names())


def test_trainable_policies_come_from_the_registry():
    from robustbench_sf.train.training import trainable_policies
    assert set(trainable_policies()) >= {"a2a", "vita", "fm_dit", "ddpm_dit", "score_unet"}
    assert "expert" not in trainable_policies() and "random" not in trainable_policies()


def test_a_class_that_names_itself_is_registered_under_that_name_only():
    from robustbench_sf.api import Perturbation
    reg = Registry("perturbation")

    class Shadow(Perturbation):
        name = "translation"

    with pytest.raises(SfbenchError, match="says name = 'translation' but is registered as 'shadow'"):
        reg.register("shadow")(Shadow)
    assert "shadow" not in reg.names()


def test_every_builtin_is_registered_under_the_name_its_class_says():
    """Decorator, class attribute and entry point: one name (the registry refuses a disagreement)."""
    from robustbench_sf.registry import POLICIES
    for reg in (POLICIES, TASKS, PERTURBATIONS):
        for name in reg.builtin_names():
            assert getattr(reg.get(name), "name", name) == name, (reg.kind, name)
