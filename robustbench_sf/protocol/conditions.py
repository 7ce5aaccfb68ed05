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
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from robustbench_sf.errors import SfbenchError
from robustbench_sf.registry import PERTURBATIONS, entry_point_tables
from robustbench_sf.util.inputs import read_text


@dataclass(frozen=True)
class Condition:
    name: str
    description: str
    perturbations: tuple[tuple[str, dict], ...] = field(default_factory=tuple)

    def build(self) -> list:
        """Instantiate the perturbations (a one-line error for unknown names or parameters)."""
        out = []
        names = [n for n, _ in self.perturbations]
        if len(set(names)) < len(names):
            twice = sorted({n for n in names if names.count(n) > 1})
            raise SfbenchError(f"condition '{self.name}' names the perturbation '{twice[0]}' twice "
                               f"(each perturbation has one random stream per episode)")
        for pname, params in self.perturbations:
            cls = PERTURBATIONS.get(pname)
            try:
                out.append(cls(**params))
            except (TypeError, ValueError) as exc:
                raise SfbenchError(f"condition '{self.name}': bad parameters for '{pname}': {exc}") from exc
        return out

    def summary(self) -> str:
        parts = [f"{n}({', '.join(f'{k}={v}' for k, v in p.items())})" if p else n for n, p in self.perturbations]
        return " + ".join(parts) or "(nothing)"


def definition_id(condition: Condition, task: str) -> str:
    """12-hex id of what an episode under ``condition`` on ``task`` does: the perturbations with all
    their parameters, defaults included, the task's scene config (image size aside: that belongs
    to the checkpoint) and the task's ``version``.
    Records are keyed by it, so editing a condition or a task never reuses old episodes."""
    from robustbench_sf.registry import TASKS

    task_cls = TASKS.get(task)
    scene = {k: v for k, v in dataclasses.asdict(task_cls().config).items() if k != "image_size"}
    perts = [[p.name, _parameters(p)] for p in condition.build()]  # defaults included: a changed
    doc = {"perturbations": perts, "task": task, "scene": scene,  # default is a changed definition
           "task_version": int(getattr(task_cls, "version", 1))}
    return hashlib.blake2b(json.dumps(doc, sort_keys=True, default=str).encode(), digest_size=6).hexdigest()


def _parameters(perturbation) -> dict:
    """Every parameter of a built perturbation, defaults included (its dataclass fields)."""
    if dataclasses.is_dataclass(perturbation):
        return dataclasses.asdict(perturbation)
    return dict(vars(perturbation))


def builtin_conditions() -> dict[str, Condition]:
    return entry_point_tables("sfbench.conditions", "condition table")


NAME_PATTERN = re.compile(r"\A[A-Za-z0-9][A-Za-z0-9_.-]{0,63}\Z")
"""Condition names become directory names in the results store: letters, digits, ``_ . -``
(``\\Z``, not ``$``: ``$`` also matches before a trailing newline)."""


def load_toml(path: str | Path) -> dict[str, Condition]:
    """Conditions from a TOML file (see module docstring). Names must match ``NAME_PATTERN`` and
    may not redefine a built-in condition; every value is checked for its type here and every
    perturbation parameter when the condition is built (one line each)."""
    try:
        doc = tomllib.loads(read_text(path, "conditions file"))
    except FileNotFoundError as exc:
        raise SfbenchError(f"no conditions file at {path}") from exc
    except (tomllib.TOMLDecodeError, UnicodeDecodeError, IsADirectoryError) as exc:
        raise SfbenchError(f"{path}: invalid TOML: {exc}") from exc
    except RecursionError:
        raise SfbenchError(f"{path}: invalid TOML: nested too deep") from None
    table = doc.get("conditions", {})
    if not isinstance(table, dict):
        raise SfbenchError(f"{path}: 'conditions' must be a table of [conditions.NAME] sections")
    builtin = builtin_conditions()
    out = {}
    for name, spec in table.items():
        where = f"{path}: condition {name!r}"
        if not NAME_PATTERN.match(name):
            raise SfbenchError(f"{where}: names may use letters, digits and _ . - only (at most 64, "
                               f"not starting with . or -)")
        if name in builtin:
            raise SfbenchError(f"{where} redefines a built-in condition; give it another name")
        if not isinstance(spec, dict):
            raise SfbenchError(f"{where} must be a table")
        unknown = set(spec) - {"description", "perturbations"}
        if unknown:
            raise SfbenchError(f"{where}: unknown keys {sorted(unknown)} (valid: description, perturbations)")
        if not isinstance(spec.get("description", ""), str):
            raise SfbenchError(f"{where}: description must be a string")
        entries = spec.get("perturbations", [])
        if not isinstance(entries, list):
            raise SfbenchError(f"{where}: perturbations must be a list of tables")
        perts = []
        for entry in entries:
            if not isinstance(entry, dict):
                raise SfbenchError(f"{where}: every perturbation must be a table, got {entry!r}")
            entry = dict(entry)
            if not isinstance(entry.get("name"), str):
                raise SfbenchError(f"{where}: every perturbation needs a 'name'")
            bad = [k for k, v in entry.items() if isinstance(v, (dict, list))]
            if bad:
                raise SfbenchError(f"{where}: parameter {bad[0]!r} must be a number, string or boolean")
            perts.append((entry.pop("name"), entry))
        out[name] = Condition(name, spec.get("description", ""), tuple(perts))
        out[name].build()  # parameters checked now, in one line, not mid-run
    return out


def all_conditions(extra_file: str | Path | None = None) -> dict[str, Condition]:
    """Built-in conditions, the current protocol file's ``[conditions.*]`` and ``extra_file``'s."""
    from robustbench_sf.protocol.definition import current

    table = builtin_conditions()
    own = current().conditions_file
    if own:
        table.update(load_toml(own))
    if extra_file and (not own or Path(extra_file).resolve() != Path(own).resolve()):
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
    from robustbench_sf.registry import TASKS

    table = all_conditions(extra_file)
    installed = set(TASKS.names())  # records of a task not installed here are no table's business
    pairs = frame[["task", "condition"]].drop_duplicates().itertuples(index=False) if len(frame) else []
    return {(t, c): definition_id(table[c], t) for t, c in pairs if c in table and t in installed}


class SharedAttr(dict):
    """A frame attribute that pandas passes on by reference: every pandas operation deep-copies
    ``DataFrame.attrs`` into its result, and for the configs of 22 rows that was about a third of
    ``sfbench report``'s time (7.5 M ``deepcopy`` calls). Treated as read-only."""

    def __deepcopy__(self, memo):
        return self


def read_current(results: str | Path, extra_file: str | Path | None = None, checkpoints: dict | None = None,
                 **filters):
    """The results store's records with one condition definition and one checkpoint per cell
    (``store.select_current``), and what was chosen. Definitions: today's, else the manifest's;
    checkpoints: ``checkpoints`` (the user's), else the last run's (``ResultsStore.name_current``),
    else the manifest's (``reference``), else the newest records'."""
    from robustbench_sf.store.manifest import manifest_choices, read_manifest
    from robustbench_sf.store.results import ResultsStore, select_current

    store = ResultsStore(results)
    frame = store.read(**filters)
    manifest = read_manifest(results)
    if manifest:  # a compacted store: its records must be the ones its manifest sealed
        from robustbench_sf.store.digest import verify_store
        verify_store(results, manifest)
    defs, named = manifest_choices(manifest) if manifest else ({}, {})
    named = {**named, **store.named_current(), **(checkpoints or {})}  # the user's choice first
    frame, chosen = select_current(frame, {**defs, **current_definitions(frame, extra_file)}, named)
    from robustbench_sf.store.digest import check_outcomes
    check_outcomes(frame, str(results))  # one checkpoint per policy now: across policies, same actions, same outcome
    configs = {}
    for task, entry in (manifest or {}).get("tasks", {}).items():
        for pol, info in (entry.get("policies") or {}).items():
            if isinstance(info.get("config"), dict):
                configs[str(info.get("checkpoint"))] = info["config"]
    configs.update(store.noted_configs())
    frame.attrs["configs"] = SharedAttr({key: configs[c] for key, c in chosen["checkpoints"].items() if c in configs})
    """(task, policy) -> the config of the row's checkpoint (its steps and traits come from it)."""
    return frame, chosen
