"""Table layouts as data: which conditions a table's columns are, which policies are its rows.

A protocol owns its layouts (``robustbench_sf.protocol.definition``; the paper's are in
``protocols/slotflow_paper.py``); plugins may add more through entry points in group
``sfbench.tables`` (each a dict name -> TableLayout); users add their own in the same TOML file as
their conditions:

    [tables.lab]
    columns = ["level0", "dim_pos", ["pos", "Pos Pert."]]   # a name, or [name, column label]
    rows = ["a2a", "mine"]                                  # optional: "all" (default) or names, in order

and table them with ``sfbench table --kind lab --conditions-file FILE``. The kind ``all`` (every
condition in the store as a column) is the core's own and needs no layout. Lookups that include
the current protocol's layouts (``get_layout``, ``all_layouts``) live in ``robustbench_sf.protocol.definition``.
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

from robustbench_sf.errors import SfbenchError
from robustbench_sf.util.inputs import read_text

SUCCESS, LATENCY = "success", "latency"
MEASURES = (SUCCESS, LATENCY)
"""What a table shows: success rates per condition, or mean act() time per policy."""



@dataclass(frozen=True)
class TableLayout:
    """``columns``: (condition, label) pairs, in order. ``rows``: "all" = every policy in the store
    except ablation variants, or a tuple of policy names = exactly those with records, in that
    order. ``traits``: (key of the policy class's ``traits()``, column label) pairs shown before the
    conditions. ``measure``: "success"
    (rates per condition) or "latency" (mean act() time per policy, as a ratio to ``baseline``). In a
    success layout that lists its rows, ``baseline`` is the row the results page pairs every other
    row against (the full method of an ablation)."""
    columns: tuple[tuple[str, str], ...] = ()
    rows: str | tuple[str, ...] = "all"
    traits: tuple[tuple[str, str], ...] = ()
    measure: str = SUCCESS
    baseline: str | None = None
    description: str = ""

    def __post_init__(self):
        if self.rows != "all" and not (isinstance(self.rows, tuple) and self.rows
                                       and all(isinstance(r, str) for r in self.rows)):
            raise SfbenchError(f"table layout rows must be \"all\" or a list of policy names, got {self.rows!r}")
        if self.measure not in MEASURES:
            raise SfbenchError(f"table layout measure must be one of {', '.join(MEASURES)}, got {self.measure!r}")


def plugin_layouts() -> dict[str, TableLayout]:
    """Layouts plugins register through entry points in group ``sfbench.tables``."""
    from robustbench_sf.registry import entry_point_tables

    return entry_point_tables("sfbench.tables", "table layouts")


def parse_layout(spec, where: str) -> TableLayout:
    """One ``[tables.NAME]`` section (see module docstring) -> TableLayout, one-line errors."""
    if not isinstance(spec, dict) or set(spec) - {"columns", "rows", "description"}:
        raise SfbenchError(f"{where} must be a table with keys columns, rows (optional), description (optional)")
    columns = spec.get("columns")
    if not isinstance(columns, list) or not columns:
        raise SfbenchError(f"{where}: columns must be a non-empty list of condition names or [name, label]")
    pairs = []
    for c in columns:
        if isinstance(c, str):
            pairs.append((c, c))
        elif isinstance(c, list) and len(c) == 2 and all(isinstance(x, str) for x in c):
            pairs.append((c[0], c[1]))
        else:
            raise SfbenchError(f"{where}: column {c!r} must be a condition name or [name, label]")
    rows = spec.get("rows", "all")
    if isinstance(rows, list) and rows and all(isinstance(r, str) for r in rows):
        rows = tuple(rows)
    elif rows != "all":
        raise SfbenchError(f"{where}: rows must be \"all\" or a non-empty list of policy names, got {rows!r}")
    return TableLayout(tuple(pairs), rows, description=str(spec.get("description", "")))


def load_toml(path: str | Path, builtin: dict[str, TableLayout]) -> dict[str, TableLayout]:
    """``[tables.NAME]`` sections of a conditions TOML file (see module docstring), checked in one
    line each; a name may not redefine one of ``builtin`` or ``all``."""
    try:
        doc = tomllib.loads(read_text(path, "conditions file"))
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise SfbenchError(f"{path}: cannot read table layouts: {exc}") from exc
    table = doc.get("tables", {})
    if not isinstance(table, dict):
        raise SfbenchError(f"{path}: 'tables' must be a table of [tables.NAME] sections")
    out = {}
    for name, spec in table.items():
        where = f"{path}: table {name!r}"
        if name in builtin or name == "all":
            raise SfbenchError(f"{where} redefines a built-in table; give it another name")
        out[name] = parse_layout(spec, where)
    return out
