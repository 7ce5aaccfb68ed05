"""A task's results page (``docs/results/<task>.md``), generated from the stored records only.

The protocol's report tables (``Protocol.report``) with Wilson 95 % intervals and n, the
vision-necessity verdict (the blind control against the sighted policies), saturated columns named
as such, what each column can rank (``discrimination``), the protocol's paired comparisons (Tango's
interval, McNemar's exact and mid-p values, Holm), what each condition costs each policy, the
blind control's self-test, what made each row, and the success plot. Regenerate with:

    sfbench report --task close_box --results results/runs --out docs/results/close_box.md
    sfbench report --results results/runs      # every task in the store + docs/results/summary.md
"""
from __future__ import annotations

from pathlib import Path

import pandas as pd

from robustbench_sf.analysis.render import points_interval, to_markdown
from robustbench_sf.analysis.tables import build_table, is_control_policy, is_sighted, paired_comparison, row_label
from robustbench_sf.errors import SfbenchError
from robustbench_sf.protocol.definition import condition_labels, current, get_layout
from robustbench_sf.protocol.table_layouts import TableLayout

SATURATED = 0.95
"""A column where every sighted policy reaches this success rate cannot rank them."""
BLIND_MAX = 0.40
"""The instrument works on a task when the blind control stays at or below this rate at the
protocol's default condition..."""
SIGHTED_MIN = 0.90
"""...and a sighted policy reaches at least this one."""


def is_control(policy: str) -> bool:
    return is_control_policy(policy)


def saturated_columns(table: dict) -> list[str]:
    """Columns in which every sighted (non-control, non-privileged) row is >= SATURATED."""
    out = []
    for j, col in enumerate(table["columns"]):
        rates = [row.cells[j].rate for row in table["rows"] if is_sighted(row.policy) and row.cells[j].n]
        if rates and min(rates) >= SATURATED:
            out.append(col)
    return out


def necessity_lines(frame: pd.DataFrame, task: str) -> list[str]:
    """Level-0 verdict per blind control: blind vs the best sighted policy, paired."""
    base = current().default_condition
    lvl0 = frame[(frame["task"] == task) & (frame["condition"] == base)]
    rates = lvl0.groupby("policy")["success"].agg(["mean", "size"])
    controls = [p for p in rates.index if is_control(p)]
    sighted = [p for p in rates.index if is_sighted(p)]
    if not controls:
        return ["No blind control was run on this task: nothing here shows that the image is needed."]
    lines = []
    for c in controls:
        best = max(sighted, key=lambda p: rates.loc[p, "mean"]) if sighted else None
        ok_blind = rates.loc[c, "mean"] <= BLIND_MAX
        ok_sighted = best is not None and rates.loc[best, "mean"] >= SIGHTED_MIN
        verdict = ("the task needs the image: the instrument works" if ok_blind and ok_sighted else
                   "the blind control succeeds too often: this task can be solved without looking" if not ok_blind
                   else "no sighted policy has been run here yet" if best is None
                   else "no sighted policy reaches 90 %: the task is not yet learnable at this profile")
        line = (f"- {base}: blind control `{c}` {100 * rates.loc[c, 'mean']:.0f} % (n={int(rates.loc[c, 'size'])})"
                + (f", best sighted `{best}` {100 * rates.loc[best, 'mean']:.0f} % (n={int(rates.loc[best, 'size'])})"
                   if best else "") + f": {verdict}.")
        lines.append(line)
    return lines


def _condition_order(conditions) -> list[str]:
    order = list(condition_labels())
    return sorted(conditions, key=lambda c: (order.index(c) if c in order else len(order), c))


def comparison_lines(frame: pd.DataFrame, task: str, a: str, b: str, conditions: list[str] | None = None) -> list[str]:
    """``a`` against ``b`` per condition (``conditions``, default every one both have) on the same
    episodes: both rates, the discordant pairs, the paired difference with Tango's interval,
    McNemar's exact and mid-p values and Holm's p (on the exact p) across the conditions of the
    comparison."""
    from robustbench_sf.analysis.stats import holm

    present = set(frame[frame["task"] == task]["policy"])
    if not {a, b} <= present:
        return []
    if conditions is not None:
        frame = frame[frame["condition"].isin(conditions)]
    lines = [f"`{a}` vs `{b}` on the same episodes: discordant pairs a-only/b-only, the paired difference "
             "a - b in points with Tango's 95 % score interval, McNemar's exact p, its mid-p and Holm's p "
             "(exact, over the conditions):", "",
             "| condition | pairs | " + f"{a} | {b} | a-only | b-only | a - b [95 %] | p | mid-p | Holm p |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    order = _condition_order({r["condition"] for r in paired_comparison(frame, task, a, b)})
    rows = sorted(paired_comparison(frame, task, a, b), key=lambda r: order.index(r["condition"]))
    for r, adj in zip(rows, holm([r["p"] for r in rows])):
        lines.append(f"| {r['condition']} | {r['pairs']} | {100 * r['a']:.0f} % | {100 * r['b']:.0f} % | "
                     f"{r['only_a']} | {r['only_b']} | {points_interval(r['diff'])} | {r['p']:.3g} | "
                     f"{r['mid_p']:.3g} | {adj:.3g} |")
    return lines + [""]


def effect_lines(frame: pd.DataFrame, task: str, control: str | None = None) -> list[str]:
    """What each condition costs each policy: its change from ``control`` on the same scene keys
    (paired difference with Tango's interval, McNemar's exact p and mid-p, Holm's p across that policy's
    conditions)."""
    from robustbench_sf.analysis.stats import holm

    control = control or current().default_condition
    frame = frame[frame["task"] == task]
    if control not in set(frame["condition"]):
        return []
    lines = [f"## What each condition costs (paired, against {control})", "",
             f"Change in success from {control} on the same scene keys, in points, with Tango's 95 % score interval "
             "for paired proportions; McNemar's exact p, its mid-p, and Holm's p (exact) across one policy's "
             "conditions. Under common random numbers the policy's noise is the same in both episodes of a pair, so "
             "the change is what the condition does.", "",
             "| policy | condition | pairs | change [95 %] | p | mid-p | Holm p |", "|---|---|---|---|---|---|---|"]
    for pol in sorted(frame["policy"].unique()):
        rows = paired_effects(frame, task, pol, control)
        order = _condition_order([r["condition"] for r in rows])
        rows.sort(key=lambda r: order.index(r["condition"]))
        for r, adj in zip(rows, holm([r["p"] for r in rows])):
            lines.append(f"| {row_label(pol)} | {r['condition']} | {r['pairs']} | {points_interval(r['diff'])} | "
                         f"{r['p']:.3g} | {r['mid_p']:.3g} | {adj:.3g} |")
    return lines + [""]


def paired_effects(frame: pd.DataFrame, task: str, policy: str, control: str | None = None) -> list[dict]:
    """Per condition other than ``control`` (default: the protocol's): ``policy``'s paired change from it."""
    from robustbench_sf.analysis.stats import mcnemar_exact, mcnemar_mid_p, paired_difference

    control = control or current().default_condition
    rows = frame[(frame["task"] == task) & (frame["policy"] == policy)]
    from robustbench_sf.analysis.paired import join_pairs, outcomes, pair_counts

    base = outcomes(rows[rows["condition"] == control], policy)
    out = []
    for cond, g in rows[rows["condition"] != control].groupby("condition"):
        joined = join_pairs(outcomes(g, policy), base)
        if joined.empty:
            continue
        counts = pair_counts(joined)
        out.append({"condition": cond, "pairs": len(joined), "diff": paired_difference(**counts),
                    "p": mcnemar_exact(counts["only_a"], counts["only_b"]),
                    "mid_p": mcnemar_mid_p(counts["only_a"], counts["only_b"]), **counts})
    return out


def crn_selftest_lines(frame: pd.DataFrame, task: str, control: str | None = None,
                       conditions_file: str | None = None) -> list[str]:
    """Self-test of common random numbers: a blind control's episodes under every visual-only
    condition (no perturbation ``changes_physics``) must equal its ``control`` episodes key by key,
    trajectory digest included. Says which held and which did not."""
    from robustbench_sf.protocol.conditions import all_conditions
    from robustbench_sf.registry import PERTURBATIONS

    control = control or current().default_condition
    frame = frame[frame["task"] == task]
    table = all_conditions(conditions_file)
    visual = [c for c in _condition_order(set(frame["condition"])) if c in table and table[c].perturbations
              and not any(getattr(PERTURBATIONS.get(n), "changes_physics", True) for n, _ in table[c].perturbations)]
    lines = []
    for pol in sorted(p for p in frame["policy"].unique() if is_control(p)):
        rows = frame[frame["policy"] == pol].set_index(["seed", "episode"])
        base = rows[rows["condition"] == control][["success", "steps", "actions_digest"]]
        for cond in visual:
            other = rows[rows["condition"] == cond][["success", "steps", "actions_digest"]]
            keys = base.index.intersection(other.index)
            if not len(keys):
                continue
            same = (base.loc[keys] == other.loc[keys]).all(axis=1)
            verdict = (f"identical to {control} on all {len(keys)} paired episodes (success, steps and trajectory "
                       "digest): common random numbers hold" if same.all() else
                       f"differs from {control} on {int((~same).sum())} of {len(keys)} paired episodes: something "
                       "other than the image changes this policy's episodes")
            lines.append(f"- `{pol}` under {cond} (visual only): {verdict}.")
    if not lines:
        return []
    return ["## Self-test: the blind control under visual-only conditions", "", *lines, ""]


def variant_layouts(frame: pd.DataFrame, task: str) -> list[tuple[str, TableLayout]]:
    """The protocol's success layouts that list their own rows and are not report tables (the
    paper's ablation and controlled tables), where the store holds an ablation variant among their
    rows: a store with no variant rows shows none of them."""
    from robustbench_sf.analysis.tables import is_ablation
    from robustbench_sf.protocol.definition import all_layouts
    from robustbench_sf.protocol.table_layouts import SUCCESS

    present = set(frame[frame["task"] == task]["policy"])
    shown = {kind for kind, _ in current().report}
    return [(kind, layout) for kind, layout in all_layouts().items()
            if kind not in shown and layout.measure == SUCCESS and layout.rows != "all"
            and any(is_ablation(p) for p in present & set(layout.rows))]


def variant_table_lines(frame: pd.DataFrame, task: str) -> list[str]:
    """Each ``variant_layouts`` table (Wilson 95 %, n), then each ablation variant in it paired
    against the layout's ``baseline`` (the full method) on the same episodes, over the table's
    columns (``comparison_lines``; the protocol's own comparisons have their section)."""
    from robustbench_sf.analysis.tables import is_ablation

    lines: list[str] = []
    for kind, layout in variant_layouts(frame, task):
        table = build_table(frame, task, kind)
        title = layout.description[:1].upper() + layout.description[1:] if layout.description else kind
        lines += [f"## {title}", "", f"`sfbench table --kind {kind}`.", "", to_markdown(table, ci=True), ""]
        rows = [r.policy for r in table["rows"]]
        if layout.baseline in rows:
            for pol in rows:
                if pol != layout.baseline and is_ablation(pol):
                    lines += comparison_lines(frame, task, pol, layout.baseline, table["conditions"])
    return lines


def report_conditions(frame: pd.DataFrame) -> list[str]:
    """The conditions of the protocol's report tables that ``frame`` holds, in table order."""
    out = []
    for kind, _ in current().report:
        out += [c for c, _ in get_layout(kind).columns if c in set(frame["condition"]) and c not in out]
    return out


def write_report(frame: pd.DataFrame, task: str, out: str | Path, command: str, chosen: dict | None = None,
                 manifest: dict | None = None) -> Path:
    """Write the page for ``task`` from records ``frame`` (already one checkpoint/definition per
    cell); plots go beside it. ``manifest``: the store's (``reference``), for what made each row.
    Returns the page's path."""
    from robustbench_sf.analysis.plots import plot_success

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    frame = frame[frame["task"] == task]
    seeds = "/".join(str(s) for s in sorted(frame["seed"].unique()))
    parts = [f"# {task}: reference results", "", f"Generated from the episode records by `{command}`.",
             "Success %, Wilson 95 % interval and episode count per cell; every policy meets the same "
             f"seeded scenes (rollout seeds {seeds}), so comparisons are paired.", "",
             "## Does the task need the image?", "", *necessity_lines(frame, task), ""]
    conditions = set(frame["condition"])
    proto = current()
    for kind, title in proto.report:
        if not conditions & {c for c, _ in get_layout(kind).columns}:
            continue
        table = build_table(frame, task, kind)
        parts += [f"## {title}", "", to_markdown(table, ci=True), ""]
        sat = saturated_columns(table)
        if sat:
            parts += [f"Saturated (every sighted policy >= {100 * SATURATED:.0f} %, so these columns cannot rank "
                      f"the methods): {', '.join(sat)}.", ""]
    parts += variant_table_lines(frame, task)
    from robustbench_sf.analysis.discrimination import discrimination_lines
    parts += discrimination_lines(frame, task, report_conditions(frame))
    for a, b in proto.comparisons:
        parts += comparison_lines(frame, task, a, b)
    parts += effect_lines(frame, task)
    parts += crn_selftest_lines(frame, task)
    from robustbench_sf.analysis.reference import provenance_lines
    parts += provenance_lines(manifest, task)
    if chosen:
        ck = ", ".join(f"`{p}` {c}" for (t, p), c in sorted(chosen.get("checkpoints", {}).items()) if t == task)
        parts += [f"Checkpoints (content hash): {ck}.", ""]
    png = plot_success(frame, task, out.with_name(f"{task}_success.png"))
    parts += [f"![success per condition]({png.name})", ""]
    out.write_text("\n".join(parts))
    return out


def summary_table(frame: pd.DataFrame, sighted: str | None = None, blind: str | None = None) -> str:
    """One row per task: success at the protocol's default condition of ``sighted`` and ``blind``
    (default: the protocol's ``summary`` pair; Wilson 95 %, n), McNemar's exact p on their paired
    episodes, the best sighted policy there (any non-control, non-privileged row), and whether the
    instrument works on that task (judged on the best)."""
    from robustbench_sf.analysis.stats import wilson

    proto = current()
    if sighted is None or blind is None:
        if proto.summary is None:
            raise SfbenchError(f"protocol {proto.name!r} names no (sighted, blind control) pair for a summary")
        sighted, blind = sighted or proto.summary[0], blind or proto.summary[1]
    base = proto.default_condition

    def text(g) -> str:
        lo, hi = wilson(int(g.sum()), len(g))
        return f"{100 * g.mean():.0f} [{100 * lo:.0f}-{100 * hi:.0f}] n={len(g)}"

    from robustbench_sf.analysis.discrimination import summary_counts

    lines = [f"| task | {sighted} {base} | {blind} (control) {base} | paired McNemar p | best sighted {base} "
             "| image needed? | columns that rank the methods |", "|---|---|---|---|---|---|---|"]
    for task in sorted(frame["task"].unique()):
        lvl0 = frame[(frame["task"] == task) & (frame["condition"] == base)]
        cells, rates = [], {}
        for pol in (sighted, blind):
            g = lvl0[lvl0["policy"] == pol]["success"]
            cells.append(text(g) if len(g) else "-")
            if len(g):
                rates[pol] = g.mean()
        cmp = [r for r in paired_comparison(frame, task, sighted, blind) if r["condition"] == base] \
            if len(rates) == 2 else []
        p = f"{cmp[0]['p']:.2g} ({cmp[0]['only_a']}/{cmp[0]['only_b']} discordant)" if cmp else "-"
        means = {pol: g.mean() for pol, g in lvl0.groupby("policy")["success"] if is_sighted(pol)}
        best = max(means, key=means.get) if means else None
        best_cell = f"`{best}` {text(lvl0[lvl0['policy'] == best]['success'])}" if best else "-"
        if blind not in rates or best is None:
            verdict = "not measured"
        elif rates[blind] > BLIND_MAX:
            verdict = "no: solvable blind"
        elif means[best] >= SIGHTED_MIN:
            verdict = "yes"
        else:
            verdict = f"yes, but no sighted policy reaches {100 * SIGHTED_MIN:.0f} %"
        counts = summary_counts(frame, task, report_conditions(frame[frame["task"] == task]))
        flagged = ", ".join(f"{counts[f]} {f}" for f in ("floor", "ceiling", "blind level") if counts[f])
        ranks = f"{counts['ranking']} of {counts['columns']}" + (f" ({flagged})" if flagged else "")
        lines.append(f"| {task} | {cells[0]} | {cells[1]} | {p} | {best_cell} | {verdict} | {ranks} |")
    return "\n".join(lines)
