"""Evaluation conditions as data: a name -> the perturbations (with parameters) it applies.

Built-in tables come from entry points in group ``sfbench.conditions`` (each a dict name ->
Condition); users add their own from a TOML file:

    [conditions.dim_pos]
    description = "dim light and a small translation"
    perturbations = [{name = "lighting", intensity_max = 0.6}, {name = "translation", max_offset = 0.05}]
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from pathlib import Path

from robustbench_sf.errors import SfbenchError
from robustbench_sf.registry import PERTURBATIONS


@dataclass(frozen=True)
class Condition:
    name: str
    description: str
    perturbations: tuple[tuple[str, dict], ...] = field(default_factory=tuple)

    def build(self) -> list:
        """Instantiate the perturbations (a one-line error for unknown names or parameters)."""
        out = []
        for pname, params in self.perturbations:
            cls = PERTURBATIONS.get(pname)
            try:
                out.append(cls(**params))
            except TypeError as exc:
                raise SfbenchError(f"condition '{self.name}': bad parameters for '{pname}': {exc}") from exc
        return out

    def summary(self) -> str:
        parts = [f"{n}({', '.join(f'{k}={v}' for k, v in p.items())})" if p else n for n, p in self.perturbations]
        return " + ".join(parts) or "(nothing)"


def builtin_conditions() -> dict[str, Condition]:
    table: dict[str, Condition] = {}
    for ep in entry_points(group="sfbench.conditions"):
        try:
            table.update(ep.load())
        except Exception as exc:
            raise SfbenchError(f"condition table '{ep.name}' ({ep.value}) failed to load: {exc}") from exc
    return table


def load_toml(path: str | Path) -> dict[str, Condition]:
    """Conditions from a TOML file (see module docstring)."""
    try:
        doc = tomllib.loads(Path(path).read_text())
    except FileNotFoundError as exc:
        raise SfbenchError(f"no conditions file at {path}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise SfbenchError(f"{path}: invalid TOML: {exc}") from exc
    out = {}
    for name, spec in doc.get("conditions", {}).items():
        perts = []
        for entry in spec.get("perturbations", []):
            entry = dict(entry)
            if "name" not in entry:
                raise SfbenchError(f"{path}: condition '{name}': every perturbation needs a 'name'")
            perts.append((entry.pop("name"), entry))
        out[name] = Condition(name, spec.get("description", ""), tuple(perts))
    return out


def all_conditions(extra_file: str | Path | None = None) -> dict[str, Condition]:
    table = builtin_conditions()
    if extra_file:
        table.update(load_toml(extra_file))
    return table


def get_condition(name: str, extra_file: str | Path | None = None) -> Condition:
    """The condition ``name`` (``--level N`` is ``level{N}``); one-line error listing valid names."""
    table = all_conditions(extra_file)
    if name not in table:
        raise SfbenchError(f"unknown condition '{name}'; valid: {', '.join(table)}")
    return table[name]
