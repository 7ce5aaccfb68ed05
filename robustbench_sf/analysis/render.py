"""Renderers: a table computed by ``tables`` (``build_table``, ``latency_table``) as Markdown, LaTeX
(best and second best marked), CSV or JSON, and the signed-points formatting of paired differences.
Nothing here reads records or computes a statistic."""
from __future__ import annotations

import numpy as np

from robustbench_sf.analysis.tables import row_label, traits
from robustbench_sf.errors import SfbenchError


def latency_markdown(table: dict) -> str:
    lines = [f"| Method | Steps | act() ms (mean) | p90 ms (median over episodes) | x {table['baseline']} |",
             "|---|---|---|---|---|"]
    lines += [f"| {p} | {s} | {m:.2f} | {q:.2f} | {r:.2f} |" for p, s, m, q, r in table["rows"]]
    return "\n".join(lines)


def _trait_cells(table: dict, policy: str) -> list[str]:
    t = traits(policy, table.get("configs", {}).get(policy))
    out = []
    for key, _ in table.get("traits", []):
        v = t.get(key, "?")
        out.append(("yes" if v else "-") if isinstance(v, bool) else str(v))
    return out


def to_markdown(table: dict, ci: bool = False) -> str:
    extra = [label for _, label in table.get("traits", [])]
    head = "| Method | Steps | " + "".join(f"{e} | " for e in extra) + " | ".join(table["columns"]) + " |"
    lines = [head, "|" + "---|" * (len(table["columns"]) + len(extra) + 2)]
    for policy, steps, cells in table["rows"]:
        lines.append(f"| {row_label(policy)} | {steps} | " + "".join(f"{t} | " for t in _trait_cells(table, policy))
                     + " | ".join(c.text(ci) for c in cells) + " |")
    notes = []
    if any(not c.complete for row in table["rows"] for c in row.cells):
        notes.append("\\* incomplete: fewer episodes than the other cells")
    if any(c.faults for row in table["rows"] for c in row.cells):
        notes.append("f=N: N episodes of the cell ended in a fault (policy crashed, hung, leaked, raised or "
                     "returned bad actions), counted as failures")
    return "\n".join(lines) + "".join("\n\n" + n for n in notes)


def _ranks(values: list[float]) -> tuple[float | None, float | None]:
    distinct = sorted({v for v in values if not np.isnan(v)}, reverse=True)
    return (distinct[0] if distinct else None, distinct[1] if len(distinct) > 1 else None)


def to_latex(table: dict, ci: bool = False) -> str:
    """booktabs table; best per column in bold, second underlined, as in the paper, except where
    they would mean nothing (a column where every row ties); ``ci`` adds the Wilson 95 % interval
    and n under each rate; incomplete cells get a footnote mark. Preamble: booktabs, amssymb."""
    n = len(table["columns"])
    extra = [label for _, label in table.get("traits", [])]
    out = ["% needs \\usepackage{booktabs} and \\usepackage{amssymb} (\\checkmark)",
           "\\begin{tabular}{ll" + "c" * (len(extra) + n) + "}", "\\toprule",
           "Method & Steps & " + "".join(f"{e} & " for e in extra) + " & ".join(table["columns"]) + " \\\\",
           "\\midrule"]
    best = []
    for j in range(n):
        rates = [round(100 * row.cells[j].rate) for row in table["rows"] if row.cells[j].n]  # as printed
        first, second = _ranks(rates)
        if len(rates) > 1 and first is not None and all(r == first for r in rates):
            first = second = None  # a saturated (or all-equal) column: nothing is best
        rest = [r for r in rates if r != first]
        if len(rest) > 1 and all(r == second for r in rest):
            second = None  # "second" would be every other row
        best.append((first, second))
    incomplete = False
    for policy, steps, cells in table["rows"]:
        parts = []
        for j, c in enumerate(cells):
            if not c.n:
                parts.append("--")
                continue
            s = f"{100 * c.rate:.0f}"
            if round(100 * c.rate) == best[j][0]:
                s = f"\\textbf{{{s}}}"
            elif round(100 * c.rate) == best[j][1]:
                s = f"\\underline{{{s}}}"
            if not c.complete:
                s += "$^{*}$"
                incomplete = True
            if c.faults:
                s += f"$^{{f{c.faults}}}$"
            if ci:
                s += f"\\,{{\\scriptsize [{100 * c.lo:.0f}--{100 * c.hi:.0f}], {c.n}}}"
            parts.append(s)
        marks = [{"yes": "\\checkmark", "-": "--"}.get(t, t.replace("_", "-")) for t in _trait_cells(table, policy)]
        out.append(f"{row_label(policy).replace('_', '-')} & {steps} & " + "".join(f"{m} & " for m in marks)
                   + " & ".join(parts) + " \\\\")
    out += ["\\bottomrule", "\\end{tabular}"]
    if ci:
        out.append("% cells: success % (bold best, underlined second), [Wilson 95 % interval], episodes")
    if incomplete:
        out.append("\\\\[2pt]{\\footnotesize $^{*}$ fewer episodes than the other cells}")
    return "\n".join(out)


def improvement_markdown(table: dict, a: str, b: str) -> str:
    """One more markdown row: per column, success of ``a`` minus success of ``b`` (points)."""
    rows = {row.policy: row.cells for row in table["rows"]}
    missing = [p for p in (a, b) if p not in rows]
    if missing:
        raise SfbenchError(f"--improvement: no records of {', '.join(missing)} in this table")
    extra = len(table.get("traits", []))
    diffs = [signed_points(x.rate - y.rate) if x.n and y.n else "-" for x, y in zip(rows[a], rows[b])]
    return f"| Improvement ({a} - {b}) | | " + "| " * extra + " | ".join(diffs) + " |"


def to_csv(table: dict) -> str:
    rows = ["method,steps," + ",".join(f"{c},{c} lo,{c} hi,{c} n,{c} faults" for c in table["columns"])]
    for policy, steps, cells in table["rows"]:
        rows.append(f"{row_label(policy)},{steps}," + ",".join(f"{c.rate:.4f},{c.lo:.4f},{c.hi:.4f},{c.n},{c.faults}"
                                                             for c in cells))
    return "\n".join(rows)


def to_json(table: dict) -> str:
    """The table as JSON: per row the policy, its label, steps and per column the success rate,
    Wilson 95 % interval, n, faults and the per-seed rates (machine-readable, e.g. for plots)."""
    import json

    rows = [{"policy": p, "label": row_label(p), "steps": s,
             "cells": {col: {"success": c.rate if c.n else None, "ci95": [c.lo, c.hi] if c.n else None, "n": c.n,
                             "faults": c.faults, "complete": c.complete,
                             "per_seed": {str(k): float(v) for k, v in c.per_seed.items()}}
                       for col, c in zip(table["columns"], cells)}}
            for p, s, cells in table["rows"]]
    return json.dumps({"task": table["task"], "kind": table["kind"], "columns": table["columns"], "rows": rows},
                      indent=1)


def signed_points(fraction: float) -> str:
    """A difference in points with its sign, rounded to a whole point; zero is printed "0", never
    "-0" or "+0"."""
    value = int(round(100 * fraction))
    return f"{value:+d}" if value else "0"


def points_interval(d: dict) -> str:
    """``paired_difference``'s result as "+12 [+3, +21]" (points)."""
    return f"{signed_points(d['diff'])} [{signed_points(d['lo'])}, {signed_points(d['hi'])}]"
