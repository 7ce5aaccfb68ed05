"""`sfbench reproduce` (a task's whole pipeline) and `sfbench plot`."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from robustbench_sf.cli.app import app, console, results_option, task_option, user_errors
from robustbench_sf.errors import SfbenchError


@app.command()
@user_errors
def reproduce(
    task: str = task_option("Task name."),
    profile: str = typer.Option("quick", help="Budget profile: test, quick or paper."),
    policy: List[str] = typer.Option([], "--policy", help="Policies [default: the six methods and a2a_blind, "
                                     "plus any installed trainable plugin]."),
    condition: List[str] = typer.Option([], "--condition", "-c", help="Conditions [default: all eight]."),
    episodes: Optional[int] = typer.Option(None, help="Episodes per seed [default: the profile's]."),
    workers: int = typer.Option(1, help="Parallel evaluation workers."),
    results: Path = results_option(),
    out_dir: Path = typer.Option(Path("results"), help="Where the tables and the plot go."),
    all_tasks: bool = typer.Option(False, help="The paper's three tasks, one after the other (ignores --task; "
                                   "a plugin's tasks run with --task)."),
    batch: int = typer.Option(10, help="Episodes each evaluation worker steps in lockstep (see `run --batch`)."),
    train_jobs: int = typer.Option(1, help="Training jobs at a time (spawned processes, one thread each)."),
) -> None:
    """demos -> train every baseline -> run every condition -> tables + plot; resumable at every stage."""
    from robustbench_sf.registry import TASKS
    from robustbench_sf.tools.reproduce import reproduce as run_all

    if batch <= 0 or train_jobs <= 0:
        raise SfbenchError("--batch and --train-jobs must be positive")
    stages = {}
    for name in (TASKS.builtin_names() if all_tasks else [task]):
        out = run_all(name, profile, policies=policy or None, conditions=condition or None, episodes=episodes,
                      workers=workers, results=results, out_dir=out_dir,
                      log=lambda m: console.print(m, soft_wrap=True), batch=batch,
                      train_jobs=train_jobs)
        for path in out["files"]:
            console.print(f"wrote [bold]{path}[/bold]")
        if out["files"] and out["files"][0].endswith(".md"):
            console.print(Path(out["files"][0]).read_text(), markup=False, highlight=False, soft_wrap=True)
        stages.update({f"{name}: {k}": v for k, v in out["timings"].items()})
    console.print("stage times (s): " + ", ".join(f"{k} {v:.0f}" for k, v in stages.items()), soft_wrap=True)


@app.command()
@user_errors
def plot(
    task: str = task_option("Task name."),
    results: Path = results_option(),
    out: Path = typer.Option(Path("success.png"), help="PNG to write."),
    kind: str = typer.Option("success", help="success (bars per condition) or recovery (success vs displacement)."),
) -> None:
    """Grouped bars: success per condition per policy, with Wilson intervals; or the recovery curve."""
    from robustbench_sf.analysis.plots import plot_recovery, plot_success
    from robustbench_sf.protocol.conditions import read_current
    from robustbench_sf.util.inputs import IMAGE_SUFFIXES, output_file

    output_file(out, "--out", IMAGE_SUFFIXES)

    plots = {"success": plot_success, "recovery": plot_recovery}
    if kind not in plots:
        raise SfbenchError(f"unknown --kind '{kind}'; valid: {', '.join(plots)}")
    frame, _ = read_current(results, task=task)
    if frame.empty:
        raise SfbenchError(f"no records for task '{task}' in {results}")
    console.print(f"plot: [bold]{plots[kind](frame, task, out)}[/bold]")
