"""Evaluation conditions as data: a name -> the perturbations (with parameters) it applies.

Built-in tables come from entry points in group ``sfbench.conditions`` (each a dict name ->
Condition); users add their own from a TOML file:

    [conditions.dim_pos]
    description = "dim light and a small translation"
    perturbations = [{name = "lighting", intensity_max = 0.6}, {name = "translation", max_offset = 0.05}]
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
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


def definition_id(condition: Condition, task: str) -> str:
    """12-hex id of what an episode under ``condition`` on ``task`` does: the perturbations with all
    their parameters, defaults included, and the task's scene config (image size aside: that belongs
    to the checkpoint).
    Records are keyed by it, so editing a condition or a task never reuses old episodes."""
    from robustbench_sf.registry import TASKS

    scene = {k: v for k, v in dataclasses.asdict(TASKS.get(task)().config).items() if k != "image_size"}
    perts = [[p.name, _parameters(p)] for p in condition.build()]  # defaults included: a changed
    doc = {"perturbations": perts, "task": task, "scene": scene}  # default is a changed definition
    return hashlib.blake2b(json.dumps(doc, sort_keys=True, default=str).encode(), digest_size=6).hexdigest()


def _parameters(perturbation) -> dict:
    """Every parameter of a built perturbation, defaults included (its dataclass fields)."""
    if dataclasses.is_dataclass(perturbation):
        return dataclasses.asdict(perturbation)
    return dict(vars(perturbation))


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


def current_definitions(frame, extra_file: str | Path | None = None) -> dict[tuple[str, str], str]:
    """(task, condition) -> the definition id the condition has today, for every pair in records
    ``frame`` whose condition is still defined (built in or in ``extra_file``)."""
    table = all_conditions(extra_file)
    pairs = frame[["task", "condition"]].drop_duplicates().itertuples(index=False) if len(frame) else []
    return {(t, c): definition_id(table[c], t) for t, c in pairs if c in table}


def read_current(results: str | Path, extra_file: str | Path | None = None, checkpoints: dict | None = None,
                 **filters):
    """The results store's records with one condition definition and one checkpoint per cell
    (``store.select_current``), and what was chosen."""
    from robustbench_sf.store import ResultsStore, select_current

    frame = ResultsStore(results).read(**filters)
    return select_current(frame, current_definitions(frame, extra_file), checkpoints)
