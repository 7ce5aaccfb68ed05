"""Table layouts as data: which conditions a table's columns are, which policies are its rows.

Built-in layouts come from entry points in group ``sfbench.tables`` (each a dict name ->
TableLayout; the paper's are in ``robustbench_sf.perturbations.paper_tables``). Users add their
own in the same TOML file as their conditions:

    [tables.lab]
    columns = ["level0", "dim_pos", ["pos", "Pos Pert."]]   # a name, or [name, column label]

and table them with ``sfbench table --kind lab --conditions-file FILE``. The kind ``all`` (every
condition in the store as a column) is the core's own and needs no layout.
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

from robustbench_sf.errors import SfbenchError

ROWS = ("all", "declared")


@dataclass(frozen=True)
class TableLayout:
    """``columns``: (condition, label) pairs, in order. ``rows``: "all" = every policy in the store
    except ablation variants, "declared" = only the policies whose class lists this layout in its
    ``tables`` attribute ({layout name: row order}), in that order. ``traits``: (key of the policy
    class's ``traits()``, column label) pairs shown before the conditions. ``measure``: "success"
    (rates per condition) or "latency" (mean act() time per policy, as a ratio to ``baseline``)."""
    columns: tuple[tuple[str, str], ...] = ()
    rows: str = "all"
    traits: tuple[tuple[str, str], ...] = ()
    measure: str = "success"
    baseline: str | None = None
    description: str = ""

    def __post_init__(self):
        if self.rows not in ROWS:
            raise SfbenchError(f"table layout rows must be one of {', '.join(ROWS)}, got {self.rows!r}")
        if self.measure not in ("success", "latency"):
            raise SfbenchError(f"table layout measure must be success or latency, got {self.measure!r}")


def builtin_layouts() -> dict[str, TableLayout]:
    from robustbench_sf.registry import entry_point_tables

    return entry_point_tables("sfbench.tables", "table layouts")


def load_toml(path: str | Path) -> dict[str, TableLayout]:
    """``[tables.NAME]`` sections of a conditions TOML file (see module docstring), checked in one
    line each; a name may not redefine a built-in layout or ``all``."""
    try:
        doc = tomllib.loads(Path(path).read_text())
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SfbenchError(f"{path}: cannot read table layouts: {exc}") from exc
    table = doc.get("tables", {})
    if not isinstance(table, dict):
        raise SfbenchError(f"{path}: 'tables' must be a table of [tables.NAME] sections")
    builtin = builtin_layouts()
    out = {}
    for name, spec in table.items():
        where = f"{path}: table {name!r}"
        if name in builtin or name == "all":
            raise SfbenchError(f"{where} redefines a built-in table; give it another name")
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
        if rows not in ROWS:
            raise SfbenchError(f"{where}: rows must be one of {', '.join(ROWS)}, got {rows!r}")
        out[name] = TableLayout(tuple(pairs), rows, description=str(spec.get("description", "")))
    return out


def all_layouts(extra_file: str | Path | None = None) -> dict[str, TableLayout]:
    out = builtin_layouts()
    if extra_file:
        out.update(load_toml(extra_file))
    return out


def get_layout(name: str, extra_file: str | Path | None = None) -> TableLayout:
    """The layout ``name``; a one-line error listing the valid ones (``all`` included)."""
    layouts = all_layouts(extra_file)
    if name not in layouts:
        raise SfbenchError(f"unknown table kind '{name}'; valid: {', '.join([*layouts, 'all'])}")
    return layouts[name]


def condition_labels(extra_file: str | Path | None = None) -> dict[str, str]:
    """condition -> the label the success layouts give it (first one wins)."""
    labels: dict[str, str] = {}
    for layout in all_layouts(extra_file).values():
        for cond, label in layout.columns:
            labels.setdefault(cond, label)
    return labels
