"""What each column of a task's tables can rank, computed from the records.

Per condition (a table column): every pair of methods (sighted rows: not a control, not privileged,
not an ablation) is compared on the episodes both ran (McNemar's exact test, Holm's correction over
the column's pairs), and the column is flagged

- ``floor``: the best method is within ``FLOOR_POINTS`` of the blind control (the task is failed
  with or without the image, so nothing is ranked);
- ``ceiling``: ``CEILING_METHODS`` or more methods are at or above ``CEILING_RATE`` (they tie at
  the top);
- ``blind level``: no method is above the blind control on the same episodes (McNemar, Holm over
  the methods) though it is more than ``FLOOR_POINTS`` higher in rate.

A column *ranks* the methods when it separates at least a third of the pairs (5 of the 15 pairs of
six methods); a flag says why one does not, or what it cannot tell apart (a ceiling column may
still separate the tied top from the rest).
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import pandas as pd

from robustbench_sf.analysis.paired import join_pairs, outcomes, pair_counts
from robustbench_sf.analysis.stats import holm, mcnemar_exact
from robustbench_sf.api import kind_of

FLOOR_POINTS = 0.10
"""A column is at the floor when its best method is at most this far (fraction) above the blind control."""
CEILING_RATE = 0.95
CEILING_METHODS = 3
ALPHA = 0.05
RANK_SHARE = 1 / 3
"""A column ranks the methods when it separates at least this share of their pairs."""


@dataclass(frozen=True)
class Column:
    """One condition's discrimination: rates (fractions) per method, the separated pairs (a > b)."""

    condition: str
    rates: dict[str, float]
    pairs: int
    separated: tuple[tuple[str, str], ...]
    control: str | None = None
    control_rate: float | None = None
    flags: tuple[str, ...] = field(default=())

    @property
    def ranks(self) -> bool:
        return self.pairs > 0 and len(self.separated) >= max(1, RANK_SHARE * self.pairs)


def _policy_kind(policy: str):
    from robustbench_sf.analysis.tables import _policy_class

    return kind_of(_policy_class(policy))


def is_method(policy: str) -> bool:
    """A sighted row that the paper's tables rank: no control, privileged check or ablation."""
    kind = _policy_kind(policy)
    return not (kind.control or kind.privileged or kind.ablation)


def _paired_p(a: pd.Series, b: pd.Series) -> tuple[float, bool]:
    """McNemar's exact p of ``a`` against ``b`` on their common keys, and whether ``a`` led."""
    counts = pair_counts(join_pairs(a, b))
    return mcnemar_exact(counts["only_a"], counts["only_b"]), counts["only_a"] > counts["only_b"]


def column(frame: pd.DataFrame, condition: str, control: str | None = None) -> Column:
    """The discrimination of ``condition`` in ``frame`` (one task's records)."""
    cell = frame[frame["condition"] == condition]
    policies = sorted(cell["policy"].unique())
    methods = [p for p in policies if is_method(p)]
    if control is None:
        controls = [p for p in policies if _policy_kind(p).control]
        control = controls[0] if controls else None
    series = {p: outcomes(cell, p) for p in methods + ([control] if control else [])}
    rates = {p: float(series[p].mean()) for p in methods}
    pairs = list(itertools.combinations(methods, 2))
    tests = [_paired_p(series[a], series[b]) for a, b in pairs]
    adjusted = holm([p for p, _ in tests]) if tests else []
    separated = tuple((a, b) if lead else (b, a) for (a, b), (_, lead), adj in zip(pairs, tests, adjusted)
                      if adj <= ALPHA)
    flags, control_rate = [], None
    if sum(r >= CEILING_RATE for r in rates.values()) >= CEILING_METHODS:
        flags.append("ceiling")
    if control is not None and rates:
        control_rate = float(series[control].mean())
        best = max(rates.values())
        if best - control_rate <= FLOOR_POINTS:
            flags.append("floor")
        else:
            vs = [_paired_p(series[m], series[control]) for m in methods]
            above = [lead and adj <= ALPHA for (_, lead), adj in zip(vs, holm([p for p, _ in vs]))]
            if not any(above):
                flags.append("blind level")
    return Column(condition, rates, len(pairs), separated, control, control_rate, tuple(flags))


def columns(frame: pd.DataFrame, task: str, conditions) -> list[Column]:
    """``column`` for each of ``conditions`` that ``task`` has records of, in that order."""
    frame = frame[frame["task"] == task]
    present = set(frame["condition"])
    return [column(frame, c) for c in conditions if c in present]


def describe(col: Column) -> str:
    """One Markdown table row: the column, its separated pairs, its flags."""
    best = max(col.rates, key=col.rates.get) if col.rates else "-"
    flag = ("ranks" if col.ranks else "ranks few") + "".join(f", {f}" for f in col.flags)
    control = f"{100 * col.control_rate:.0f} %" if col.control_rate is not None else "-"
    pairs = ", ".join(f"{a} > {b}" for a, b in col.separated) or "none"
    return (f"| {col.condition} | {len(col.separated)} of {col.pairs} | "
            f"`{best}` {100 * col.rates.get(best, float('nan')):.0f} % | {control} | {flag} | {pairs} |")


def discrimination_lines(frame: pd.DataFrame, task: str, conditions) -> list[str]:
    """The results page's section: per column, what it separates and whether it can rank at all."""
    cols = columns(frame, task, conditions)
    if not cols:
        return []
    ranking = sum(c.ranks for c in cols)
    return ["## What each column can rank", "",
            f"Per condition, the pairs of methods (sighted rows; no control, privileged check or ablation) that "
            f"McNemar's exact test separates on the same episodes (Holm over the column's pairs, alpha {ALPHA}). "
            f"Flags: **floor** (the best method within {100 * FLOOR_POINTS:.0f} points of the blind control), "
            f"**ceiling** ({CEILING_METHODS} or more methods >= {100 * CEILING_RATE:.0f} %), **blind level** (no "
            f"method above the blind control on the same episodes, Holm over the methods). A column ranks the "
            f"methods when it separates at least a third of their pairs: "
            f"{ranking} of {len(cols)} columns here.", "",
            "| condition | pairs separated | best method | blind control | verdict | separated (a > b) |",
            "|---|---|---|---|---|---|", *(describe(c) for c in cols), ""]


def summary_counts(frame: pd.DataFrame, task: str, conditions) -> dict:
    """{"columns", "ranking", "floor", "ceiling", "blind level"} for ``task``."""
    cols = columns(frame, task, conditions)
    return {"columns": len(cols), "ranking": sum(c.ranks for c in cols),
            **{f: sum(f in c.flags for c in cols) for f in ("floor", "ceiling", "blind level")}}


def flag_lines(frame: pd.DataFrame, task: str, conditions) -> list[str]:
    """Short lines for ``sfbench table``: each flagged column and how many columns rank."""
    cols = columns(frame, task, conditions)
    if not cols or not any(c.pairs for c in cols):  # fewer than two methods: nothing to rank
        return []
    out = [f"columns that rank the methods: {sum(c.ranks for c in cols)} of {len(cols)}"]
    for c in cols:
        if c.flags:
            out.append(f"  {c.condition}: {', '.join(c.flags)} ({len(c.separated)} of {c.pairs} pairs separated)")
    return out
