"""The perturbation contract, re-exported: ``Perturbation`` is defined in ``robustbench_sf.api``
(the core owns the contracts). Hooks, in order per episode: on_model -> task reset -> on_reset ->
on_step(t) before every control step -> undo; see the api module and docs/plugins.md."""
from robustbench_sf.api import Perturbation  # noqa: F401

__all__ = ["Perturbation"]
