"""`sfbench table`: the paper's tables from the records (one task or every task, md/LaTeX/CSV/JSON)."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from robustbench_sf.cli.app import app, console, emit, err_console, results_option, user_errors
from robustbench_sf.cli.args import parse_pairs
from robustbench_sf.errors import SfbenchError


@app.command()
@user_errors
def table(
    task: Optional[str] = typer.Option(None, help="Task name [default: every task in the store, one table each]."),
    kind: Optional[str] = typer.Option(None, help="A table layout: the protocol's (the paper's: main, "
                                       "displacement, ablation, controlled, latency), yours ([tables.NAME] in "
                                       "--conditions-file), or all (every condition in the store) [default: the "
                                       "protocol's first report table]."),
    fmt: str = typer.Option("md", "--format", help="md, latex, csv or json."),
    ci: bool = typer.Option(False, help="Show Wilson 95% intervals and episode counts."),
    per_seed: bool = typer.Option(False, help="Also print the per-seed success rates."),
    compare: Optional[str] = typer.Option(None, help="A,B: McNemar's exact test between two policies."),
    costs: bool = typer.Option(False, help="Also print what each condition costs each policy: its paired change "
                               "from the protocol's default condition on the same scene keys (Tango's "
                               "interval, McNemar's exact p)."),
    improvement: Optional[str] = typer.Option(None, help="A,B: add a row with A's success minus B's (md)."),
    episodes: Optional[int] = typer.Option(None, help="Expected episodes per cell (marks incomplete ones)."),
    results: Path = results_option(),
    out: Optional[Path] = typer.Option(None, help="Also write the table(s) to this file."),
    conditions_file: Optional[Path] = typer.Option(None, help="TOML file with more conditions."),
    checkpoint: List[str] = typer.Option([], "--checkpoint", help="POLICY=ID: table this checkpoint id of a "
                                         "policy (repeatable) [default: the one with the newest records]."),
    reference: Optional[Path] = typer.Option(None, help="A reference store (e.g. results/reference, shipped): "
                                             "your policies become rows of its table, each paired with every "
                                             "reference row on the scene keys whose fingerprints match."),
) -> None:
    """The paper's tables from the stored episode records (one checkpoint per policy and the current
    definition of each condition: older records are left out, and the footer says so)."""
    from robustbench_sf.protocol.conditions import read_current
    from robustbench_sf.protocol.definition import default_kind
    from robustbench_sf.util.inputs import output_file

    kind = kind or default_kind()
    output_file(out, "--out")
    if fmt not in ("md", "latex", "csv", "json"):
        raise SfbenchError(f"unknown --format '{fmt}'; valid: md, latex, csv, json")
    named = dict(parse_pairs(checkpoint, "--checkpoint"))
    frame, chosen = read_current(results, conditions_file, named)
    if reference is not None:
        return _with_reference(frame, chosen, reference, task, kind, ci, fmt, conditions_file, results)
    tasks = [task] if task else sorted(frame["task"].unique())
    if not tasks:
        raise SfbenchError(f"no records in {results}; run some with `sfbench run`")
    texts = []
    for name in tasks:
        heading = f"{'%' if fmt == 'latex' else '#' if fmt == 'csv' else '###'} {name}"
        if not task and fmt != "json":
            console.print(heading, markup=False, highlight=False)
        text = _one_table(frame, chosen, name, kind, fmt, ci, per_seed, compare, improvement, episodes,
                          str(conditions_file) if conditions_file else None, results, costs)
        texts.append(text if task or fmt == "json" else f"{heading}\n\n{text}")
    if fmt == "json":  # one JSON document on stdout: the table, or a list of them without --task
        doc = texts[0] if task else "[\n" + ",\n".join(texts) + "\n]"
        emit(doc, out)
    elif out:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text("\n\n".join(texts) + "\n")


def _one_table(frame, chosen: dict, task: str, kind: str, fmt: str, ci: bool, per_seed: bool,
               compare: Optional[str], improvement: Optional[str], episodes: Optional[int],
               conditions_file: Optional[str] = None, results: Optional[Path] = None, costs: bool = False) -> str:
    """Print one task's table (+ footer, per-seed rates, McNemar) and return its text."""
    from robustbench_sf.analysis.render import latency_markdown, to_csv, to_json, to_latex, to_markdown
    from robustbench_sf.analysis.tables import build_table, latency_table, paired_comparison
    from robustbench_sf.protocol.definition import get_layout
    from robustbench_sf.protocol.table_layouts import LATENCY

    if kind != "all" and get_layout(kind, conditions_file).measure == LATENCY:
        text = latency_markdown(latency_table(frame, task, kind, conditions_file))
        emit(text)
        return text
    tab = build_table(frame, task, kind, expected=episodes, conditions_file=conditions_file)
    text = {"md": lambda: to_markdown(tab, ci), "latex": lambda: to_latex(tab, ci), "csv": lambda: to_csv(tab),
            "json": lambda: to_json(tab)}[fmt]()
    if improvement:
        pair = [x.strip() for x in improvement.split(",")]
        if len(pair) != 2 or fmt != "md":
            raise SfbenchError(f"--improvement takes two policies and --format md, got {improvement!r}")
        from robustbench_sf.analysis.render import improvement_markdown
        body, sep, footnote = text.partition("\n\n")  # the row goes above an "incomplete" footnote
        text = body + "\n" + improvement_markdown(tab, *pair) + sep + footnote
    if fmt != "json":  # JSON is printed whole by the caller; the footer of JSON and CSV goes to stderr
        emit(text)
    ckpts = ", ".join(f"{p}={c}" for (t, p), c in sorted(chosen["checkpoints"].items()) if t == task)
    from robustbench_sf.analysis.reference import left_out_lines
    dropped = "".join(f"; {line}" for line in left_out_lines(chosen))
    rows = frame[frame["task"] == task]
    batches = sorted({int(b) for b in rows["batch"]}) if "batch" in rows and len(rows) else []
    batch = f"; evaluated at --batch {', '.join(map(str, batches))}" if batches and batches != [1] else ""
    hidden = (f"; also in the store, not in this table: {', '.join(tab['not_shown'])} (--kind all shows every "
              "condition)" if tab["not_shown"] else "")
    footer = err_console if fmt in ("json", "csv") else console
    footer.print(f"checkpoints: {ckpts}{dropped}{batch}{hidden}", markup=False, style="dim", soft_wrap=True)
    from robustbench_sf.analysis.discrimination import flag_lines
    for line in flag_lines(frame, task, tab["conditions"]):
        footer.print(line, markup=False, style="dim", soft_wrap=True)
    from robustbench_sf.run.adaptive import describe, markers
    for marker in markers(results, task) if results else []:
        footer.print("adaptive: " + describe(marker), markup=False, style="dim", soft_wrap=True)
    if per_seed:
        for pol, _, cells in tab["rows"]:
            console.print(f"{pol}: " + "  ".join(
                f"{col}: " + "/".join(f"{100 * v:.0f}" for v in c.per_seed.values())
                for col, c in zip(tab["columns"], cells)), markup=False)
    if compare:
        names = [x.strip() for x in compare.split(",")]
        if len(names) != 2:
            raise SfbenchError(f"--compare takes two policies, got {compare!r}")
        for r in paired_comparison(frame, task, *names):
            console.print(f"{r['condition']}: {names[0]} {100 * r['a']:.0f}% vs {names[1]} {100 * r['b']:.0f}% on "
                          f"{r['pairs']} paired episodes; discordant {r['only_a']}/{r['only_b']}, "
                          f"McNemar exact p = {r['p']:.3g}", markup=False)
    if costs:
        from robustbench_sf.analysis.report import effect_lines
        lines = effect_lines(frame, task)
        console.print("\n".join(lines[:1] + lines[4:]) if lines else "no condition to pair against the default one",
                      markup=False, highlight=False)
    return text


def _with_reference(frame, chosen: dict, reference: Path, task: Optional[str], kind: str, ci: bool, fmt: str,
                    conditions_file: Optional[Path], results: Optional[Path] = None) -> None:
    """`table --reference`: the reference table with the user's policies as new rows, and the
    paired tests of each against every reference row on fingerprint-matched scene keys."""
    import json

    import pandas as pd

    from robustbench_sf.analysis import pairing
    from robustbench_sf.analysis.render import to_csv, to_json, to_latex, to_markdown
    from robustbench_sf.analysis.tables import YOURS, build_table
    from robustbench_sf.protocol.conditions import SharedAttr, read_current

    ref, ref_chosen = read_current(reference, conditions_file)
    if ref.empty:
        raise SfbenchError(f"no reference records in {reference}")
    if frame.empty:
        raise SfbenchError(f"no records of yours in {results} to add to the reference; run your policy into it "
                           "first (sfbench run --results ...)")
    tasks = [task] if task else sorted(set(frame["task"]) & set(ref["task"]))
    if not tasks:
        raise SfbenchError(f"no task of {sorted(set(frame['task']))} is in the reference store {reference}")
    for name in tasks:
        mine, theirs = frame[frame["task"] == name], ref[ref["task"] == name]
        if theirs.empty:
            raise SfbenchError(f"the reference store {reference} has no records of task '{name}'")
        ref_ckpt = {p: c for (t, p), c in ref_chosen["checkpoints"].items() if t == name}
        mine = mine[[ref_ckpt.get(p) != c for p, c in zip(mine["policy"], mine["checkpoint"])]].copy()
        clash = mine["policy"].isin(set(theirs["policy"]))  # the same method, your own checkpoint
        renamed = set(mine.loc[clash, "policy"])
        mine.loc[clash, "policy"] = mine.loc[clash, "policy"] + YOURS
        new = sorted(set(mine["policy"]))
        if not new:
            raise SfbenchError(f"every policy of yours on {name} is already a reference row with the same "
                               f"checkpoint; nothing new to compare")
        mine = mine[mine["policy"].isin(new) & mine["condition"].isin(set(theirs["condition"]))]
        matched, summary = pairing.match(mine, theirs)
        both = pd.concat([theirs, mine], ignore_index=True)
        configs = {**ref.attrs.get("configs", {}), **{(t, p + YOURS if p in renamed else p): c for (t, p), c
                                                       in frame.attrs.get("configs", {}).items() if t == name}}
        both.attrs["configs"] = SharedAttr(configs)  # your rows' steps come from your checkpoints
        table = build_table(both, name, kind, conditions_file=str(conditions_file) if conditions_file else None)
        rows = pairing.against_reference_rows(theirs, matched, name, new) if summary["matched"] else []
        if fmt == "json":
            emit(json.dumps({"table": json.loads(to_json(table)), "fingerprints": summary, "renamed": {
                p: p + YOURS for p in sorted(renamed)}, "comparisons": [
                {k: v for k, v in r.items()} for r in rows]}, indent=1, default=float))
            continue
        head = {"md": "###", "latex": "%", "csv": "#"}[fmt]
        lead = head + " " if fmt != "md" else ""  # comment lines in LaTeX and CSV; plain lines in Markdown
        console.print(f"{head} {name}: reference rows and yours ({', '.join(new)})", markup=False, highlight=False)
        emit({"md": lambda: to_markdown(table, ci=True), "latex": lambda: to_latex(table, ci=True),
              "csv": lambda: to_csv(table)}[fmt]())
        console.print(lead + pairing.summary_line(summary), markup=False, highlight=False, soft_wrap=True)
        if renamed:
            console.print(f"{lead}your {', '.join(sorted(renamed))} (also a reference row, with another checkpoint) "
                          f"is shown as {', '.join(p + YOURS for p in sorted(renamed))}", markup=False,
                          highlight=False, soft_wrap=True)
        if rows:
            console.print("", markup=False)
            emit({"md": pairing.against_reference_markdown, "latex": pairing.against_reference_latex,
                  "csv": pairing.against_reference_csv}[fmt](rows))
        yours = dict(zip(mine["policy"], mine["checkpoint"]))
        console.print(f"{lead}checkpoints: reference " + ", ".join(f"{p}={c}" for p, c in sorted(ref_ckpt.items()))
                      + "; yours " + ", ".join(f"{p}={c}" for p, c in sorted(yours.items())),
                      markup=False, style="dim", soft_wrap=True)
