"""`sfbench sweep`: success against the dose of one perturbation parameter, paired on the same scenes."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from robustbench_sf.cli.app import app, console, emit, results_option, task_option, user_errors


@app.command()
@user_errors
def sweep(
    task: str = task_option("Task name."),
    policy: List[str] = typer.Option([], "--policy", help="Policy (repeatable)."),
    perturbation: str = typer.Option(..., help="Registered perturbation (a plugin's too)."),
    param: str = typer.Option(..., help="Its numeric parameter to vary."),
    values: str = typer.Option(..., help="Doses: 0,0.03,0.06 or a range START:STOP:N."),
    seeds: str = typer.Option("42,43,44", help="Comma-separated rollout seeds."),
    episodes: int = typer.Option(20, help="Episodes per seed and dose."),
    profile: str = typer.Option("quick", help="Profile of the default checkpoints."),
    checkpoint: List[str] = typer.Option([], "--checkpoint", help="POLICY=PATH (repeatable)."),
    results: Path = results_option(),
    workers: int = typer.Option(1, help="Parallel worker processes."),
    batch: int = typer.Option(10, help="Episodes stepped in lockstep (see `run --batch`)."),
    out: Optional[Path] = typer.Option(None, help="Write the table (.md) and plot (.png) under this prefix "
                                       "[default: RESULTS/../sweeps/TASK_PERTURBATION_PARAM]."),
    run_missing: bool = typer.Option(True, "--run/--no-run", help="Run the episodes not stored yet; --no-run "
                                     "tables and plots what RESULTS holds (no checkpoint needed)."),
) -> None:
    """One condition per dose (kept in RESULTS/.sweeps/ as TOML, keyed by definition like any
    condition), run on the same scene keys; a table and a plot of success against dose."""
    from robustbench_sf.cli.args import parse_pairs, parse_seeds
    from robustbench_sf.errors import SfbenchError
    from robustbench_sf.protocol.conditions import read_current
    from robustbench_sf.run.runner import RunSpec, run
    from robustbench_sf.tools.sweep import (
        dose_markdown,
        dose_table,
        halving_lines,
        parse_values,
        plot_doses,
        sweep_conditions,
    )

    if not policy:
        raise SfbenchError("give at least one --policy (e.g. --policy expert)")
    doses = parse_values(values)
    toml, names = sweep_conditions(perturbation, param, doses, results)
    seed_list, _ = parse_seeds(seeds)
    spec = RunSpec(task, tuple(names), tuple(dict.fromkeys(policy)), tuple(seed_list), episodes, profile,
                   dict(parse_pairs(checkpoint, "--checkpoint")), str(results), conditions_file=str(toml),
                   batch=batch)
    done = run(spec, workers=workers) if run_missing else {"ran": 0, "skipped": "all"}
    frame, _ = read_current(results, toml, task=task, condition=names, policy=list(spec.policies))
    if frame.empty:
        raise SfbenchError(f"no records of these doses in {results} for {', '.join(spec.policies)} on {task}; "
                           "run the sweep without --no-run first")
    table = dose_table(frame, task, names, doses, param)
    text = dose_markdown(table, param)
    halves = halving_lines(table, param)
    if halves:  # where success halves (linear between doses), with its interval from the Wilson bounds
        text += ("\n\nWhere success halves (linear between doses; 95 % interval from the Wilson bounds):\n\n"
                 + "\n".join(halves))
    emit(text)
    prefix = out or Path(results).parent / "sweeps" / f"{task}_{perturbation.split(':')[-1]}_{param}"
    prefix.parent.mkdir(parents=True, exist_ok=True)
    again = (f"sfbench sweep --task {task} " + " ".join(f"--policy {p}" for p in spec.policies)
             + f" --perturbation {perturbation} --param {param} --values {values} --seeds {seeds} --episodes {episodes}"
             f" --results {results} --no-run --out {prefix}")
    Path(f"{prefix}.md").write_text(f"# {task}: success against {perturbation}.{param}\n\nGenerated from the stored "
                                    f"records by `{again}` (the dose conditions: {toml}).\n\n{text}\n\n"
                                    f"![success against dose]({Path(f'{prefix}.png').name})\n")
    png = plot_doses(table, param, f"{task}: {perturbation} {param}", f"{prefix}.png")
    console.print(f"{done['ran']} episodes run, {done['skipped']} already stored; wrote {prefix}.md and {png}",
                  markup=False, highlight=False, soft_wrap=True)
