"""The paper's tables, computed from episode records only.

A cell is the success rate averaged over rollout seeds, with a Wilson 95 % interval over all its
episodes and the episode count; a cell with fewer episodes than the others in its table (or than
``expected``) is marked incomplete ("*"), never silently computed on fewer.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pandas as pd

from robustbench_sf.analysis.stats import mcnemar_exact, mcnemar_mid_p, paired_difference, wilson
from robustbench_sf.api import kind_of
from robustbench_sf.errors import SfbenchError
from robustbench_sf.protocol.definition import all_layouts, condition_labels, default_kind, get_layout
from robustbench_sf.protocol.table_layouts import LATENCY, SUCCESS, TableLayout


@dataclass
class Cell:
    rate: float  #: mean over seeds of the per-seed success rate
    lo: float
    hi: float
    n: int
    per_seed: dict
    complete: bool = True
    faults: int = 0
    """Episodes that ended in a fault (crash, timeout, memory, bad action), not a task failure;
    they count as failures in ``rate``."""

    def text(self, ci: bool = False) -> str:
        if self.n == 0:
            return "-"
        s = f"{100 * self.rate:.0f}"
        if ci:
            s += f" [{100 * self.lo:.0f}-{100 * self.hi:.0f}] n={self.n}"
        return s + ("" if self.complete else "*") + (f" f={self.faults}" if self.faults else "")


class Row(NamedTuple):
    """One table row: the policy (registry name), its inference steps (or "?"), one ``Cell`` per
    column. A tuple, so ``policy, steps, cells = row`` still works."""

    policy: str
    steps: object
    cells: list


def is_sighted(policy: str) -> bool:
    """A row that looks at the image and is not a privileged check (``kind_of``: not a control, not
    privileged); ablation variants count as sighted."""
    kind = kind_of(_policy_class(policy))
    return not (kind.control or kind.privileged)


def is_control_policy(policy: str) -> bool:
    """A blind control (``kind_of(...).control``)."""
    return bool(kind_of(_policy_class(policy)).control)


def cell(frame: pd.DataFrame) -> Cell:
    if frame.empty:
        return Cell(float("nan"), float("nan"), float("nan"), 0, {})
    per_seed = frame.groupby("seed")["success"].mean().to_dict()
    lo, hi = wilson(int(frame["success"].sum()), len(frame))
    faults = int((frame["failure"].fillna("") != "").sum()) if "failure" in frame else 0
    return Cell(float(np.mean(list(per_seed.values()))), lo, hi, len(frame), per_seed, faults=faults)


def build_table(frame: pd.DataFrame, task: str, kind: str | None = None, expected: int | None = None,
                conditions_file: str | None = None) -> dict:
    """{"columns": [...], "rows": [(policy, steps, [Cell...])], "traits": [...]} for ``task``, laid
    out by the registered table layout ``kind`` (``table_layouts``; ``all``: every condition in the
    store; None: the protocol's first report table), your TOML layouts included when
    ``conditions_file`` has them."""
    kind = kind or default_kind()
    layout = _success_layout(frame, kind, conditions_file)
    configs = frame.attrs.get("configs", {})
    frame = frame[frame["task"] == task]
    if frame.empty:
        raise SfbenchError(f"no records for task '{task}' in the results store")
    cols = list(layout.columns)
    policies = sorted(frame["policy"].unique())
    if layout.rows != "all":  # the layout lists its rows, in order
        policies = [p for p in layout.rows if p in set(policies)]
        if not policies:
            raise SfbenchError(f"no records of the policies in the '{kind}' table for task '{task}'")
    else:  # the ablation variants have their own tables
        policies = [p for p in policies if not is_ablation(p)] or policies
    rows = []
    for policy in policies:
        sub = frame[frame["policy"] == policy]
        rows.append(Row(policy, _steps(policy, configs.get((task, policy))),
                     [cell(sub[sub["condition"] == c]) for c, _ in cols]))
    full = expected or max((c.n for row in rows for c in row.cells), default=0)
    for row in rows:
        for c in row.cells:
            c.complete = c.n == 0 or c.n >= full  # an empty cell shows "-" on its own
    return {"task": task, "kind": kind, "columns": [label for _, label in cols], "rows": rows,
            "configs": {p: c for (t, p), c in configs.items() if t == task},
            "conditions": [c for c, _ in cols], "traits": list(layout.traits),
            "not_shown": sorted(set(frame["condition"]) - {c for c, _ in cols})}


def _success_layout(frame: pd.DataFrame, kind: str, conditions_file: str | None) -> TableLayout:
    if kind == "all":
        return TableLayout(tuple(all_columns(frame, conditions_file)))
    layout = get_layout(kind, conditions_file)
    if layout.measure != SUCCESS:
        raise SfbenchError(f"table kind '{kind}' is a {layout.measure} table, not a success table")
    return layout


YOURS = "-yours"
"""``table --reference`` renames a policy of yours that is also a reference row (the same method,
your own checkpoint) ``<name>-yours``; its class is still ``<name>``'s."""


def _policy_class(policy: str):
    """The registered class of ``policy`` (of ``<name>`` for ``<name>-yours``), or None for a name no
    longer registered (old records)."""
    from robustbench_sf.registry import POLICIES
    for name in (policy, policy[: -len(YOURS)] if policy.endswith(YOURS) else None):
        if name:
            try:
                return POLICIES.get(name)
            except SfbenchError:
                continue
    return None


def _steps(policy: str, config: dict | None = None):
    """A row's network evaluations per chunk: from its checkpoint's config (``config``, the header's,
    noted beside the records or in the manifest) when known, else the policy class's defaults."""
    cls = _policy_class(policy)
    if cls is None:
        return config.get("flow_steps", config.get("steps", "?")) if config else "?"
    return cls.summary(config)["steps"] if config else cls.summary()["steps"]


def all_columns(frame: pd.DataFrame, conditions_file: str | None = None) -> list[tuple[str, str]]:
    """Every condition in ``frame`` as a column (kind ``all``): the conditions of the registered
    layouts in their order with their labels, then the others (your TOML ones) by name."""
    labels = condition_labels(conditions_file)
    present = set(frame["condition"])
    known = [(c, labels[c]) for c in labels if c in present]
    return known + [(c, c) for c in sorted(present - set(labels))]


def is_ablation(policy: str) -> bool:
    """True for the ablation variants (class attribute ``ablation``): they have their own tables."""
    return bool(kind_of(_policy_class(policy)).ablation)


def row_label(policy: str) -> str:
    """The policy's name as a table row: controls (class attribute ``control``, e.g. the blind
    policy) and privileged checks (``privileged``, e.g. the expert) say what they are."""
    cls = _policy_class(policy)
    if kind_of(cls).control:
        return f"{policy} (control)"
    if kind_of(cls).privileged:
        return f"{policy} (privileged)"
    return policy


def traits(policy: str, config: dict | None = None) -> dict:
    """What a policy says about itself for the ablation table (backbone, semantic, spatial), read
    from its checkpoint's ``config`` when known."""
    fn = getattr(_policy_class(policy), "traits", None)
    return (fn(config) if config else fn()) if fn else {}


def latency_table(frame: pd.DataFrame, task: str, kind: str | None = None, conditions_file: str | None = None) -> dict:
    """Mean act() time per policy over every stored episode of ``task`` (ms) and its ratio to the
    layout's ``baseline`` policy (the paper's: A2A). ``kind``: a latency layout (default: the first)."""
    if kind is None:
        kind = next((n for n, lay in all_layouts(conditions_file).items() if lay.measure == LATENCY), None)
        if kind is None:
            raise SfbenchError("no latency table layout is registered")
    layout = get_layout(kind, conditions_file)
    frame = frame[frame["task"] == task]
    if frame.empty:
        raise SfbenchError(f"no records for task '{task}' in the results store")
    means = frame.groupby("policy")["infer_ms_mean"].mean().to_dict()
    p90 = frame.groupby("policy")["infer_ms_p90"].median().to_dict()
    base = means.get(layout.baseline) if layout.baseline else None
    rows = []
    for pol in sorted(means, key=means.get):
        rows.append((pol, _steps(pol, frame.attrs.get("configs", {}).get((task, pol))), means[pol], p90[pol],
                     means[pol] / base if base else float("nan")))
    return {"task": task, "kind": kind, "rows": rows, "baseline": layout.baseline}


def paired_comparison(frame: pd.DataFrame, task: str, a: str, b: str) -> list[dict]:
    """Per condition, on the episode keys both policies ran: both rates, the discordant counts,
    McNemar's exact and mid-p values and the paired difference (Tango's interval)."""
    from robustbench_sf.analysis.paired import join_pairs, outcomes, pair_counts

    key = ("condition", "seed", "episode")
    rows = frame[frame["task"] == task]
    joined = join_pairs(outcomes(rows, a, key), outcomes(rows, b, key))
    out = []
    for cond, g in joined.groupby(level="condition"):
        n = pair_counts(g)
        out.append({"condition": cond, "pairs": len(g), "a": float(g["a"].mean()), "b": float(g["b"].mean()),
                    "only_a": n["only_a"], "only_b": n["only_b"], "p": mcnemar_exact(n["only_a"], n["only_b"]),
                    "mid_p": mcnemar_mid_p(n["only_a"], n["only_b"]), "diff": paired_difference(**n)})
    return out
