"""`sfbench`: the command line. Each command parses, calls one core function, renders the result."""
from __future__ import annotations

import functools
import sys
from pathlib import Path
from typing import List, Optional

import typer
from rich.console import Console
from rich.table import Table

import robustbench_sf  # noqa: F401  (MUJOCO_GL=egl before anything imports mujoco)
from robustbench_sf.errors import SfbenchError

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Out-of-distribution robustness benchmark for visuomotor robot policies.")
console = Console()
err_console = Console(stderr=True)


def user_errors(fn):
    """Turn SfbenchError (bad input, missing or corrupt file) into one red line and exit code 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except SfbenchError as exc:
            err_console.print(f"[red]error:[/red] {exc}", highlight=False, soft_wrap=True)
            raise typer.Exit(2)

    return wrapper


@app.command("list")
@user_errors
def list_cmd() -> None:
    """Show the registered tasks, perturbations and policies."""
    from robustbench_sf.registry import PERTURBATIONS, POLICIES, TASKS

    table = Table(title="tasks")
    for col in ("name", "target object", "horizon", "image", "camera", "nominal xy (m)", "workspace (m)"):
        table.add_column(col)
    for name, cls in TASKS.items():
        c = cls.config_cls()
        table.add_row(name, cls.target_object, str(c.horizon), f"{c.image_size}px", c.camera,
                      f"{c.nominal_xy} +-{c.train_jitter}", str(c.workspace))
    console.print(table)
    table = Table(title="perturbations")
    table.add_column("name")
    table.add_column("parameters")
    table.add_column("what it does")
    for name, cls in PERTURBATIONS.items():
        table.add_row(name, str(cls().params()), " ".join((cls.__doc__ or "").split()))
    console.print(table)
    from robustbench_sf.conditions import all_conditions

    table = Table(title="conditions")
    for col in ("name", "what", "perturbations"):
        table.add_column(col)
    for name, cond in all_conditions().items():
        table.add_row(name, cond.description, cond.summary())
    console.print(table)
    if POLICIES.names():
        console.print("policies: " + ", ".join(POLICIES.names()))
    for registry in (TASKS, PERTURBATIONS, POLICIES):
        for name, error in registry.load_errors.items():
            err_console.print(f"[yellow]warning:[/yellow] {registry.kind} plugin '{name}' failed to load: {error}")


@app.command()
@user_errors
def demos(
    task: str = typer.Option("close_box", help="Task name (see `sfbench list`)."),
    n: int = typer.Option(99, help="Successful expert episodes to keep."),
    out: Optional[Path] = typer.Option(None, help="Dataset directory [default: data/demos/TASK]."),
    seed: int = typer.Option(0, help="Seed of the demo scenes."),
    image_size: Optional[int] = typer.Option(None, help="Camera side in pixels [default: the task's]."),
) -> None:
    """Record scripted-expert demonstrations (successful episodes only) to a dataset directory."""
    from robustbench_sf.demos import generate_demos

    out = out or Path("data/demos") / task
    s = generate_demos(task, n, out, seed=seed, image_size=image_size)
    console.print(f"wrote {s['kept']} episodes ({s['steps']} steps, {s['discarded']} discarded) to "
                  f"[bold]{s['path']}[/bold]: {s['bytes'] / 1e6:.1f} MB in {s['seconds']:.1f} s")


def resolve_condition_name(condition: Optional[str], level: Optional[int]) -> str:
    if condition and level is not None:
        raise SfbenchError("give --condition or --level, not both")
    return f"level{level}" if level is not None else (condition or "level0")


@app.command()
@user_errors
def expert(
    task: str = typer.Option("close_box", help="Task name (see `sfbench list`)."),
    episodes: int = typer.Option(50, help="Seeded episodes to run."),
    condition: Optional[str] = typer.Option(None, "--condition", "-c", help="Condition name [default: level0]."),
    level: Optional[int] = typer.Option(None, help="Shorthand: --level N is --condition levelN."),
    perturbation: List[str] = typer.Option([], "--perturbation", "-p", help="Extra perturbation (repeatable)."),
    conditions_file: Optional[Path] = typer.Option(None, help="TOML file with more conditions."),
    seed: int = typer.Option(42, help="Rollout seed."),
    video: Optional[Path] = typer.Option(None, help="Also write episode 0 as a GIF/MP4 here."),
) -> None:
    """Run the scripted expert and report its success rate (and optionally a video)."""
    from robustbench_sf.demos import expert_success

    cond = resolve_condition_name(condition, level)
    res = expert_success(task, episodes, cond, perturbation, seed=seed, conditions_file=conditions_file)
    console.print(f"{task} ({res['condition']}): expert success {res['successes']}/{res['episodes']} = "
                  f"{100 * res['rate']:.0f}% (mean {res['mean_steps']:.0f} steps)")
    if video:
        from robustbench_sf.video import expert_video

        path = expert_video(task, video, cond, perturbation, seed=seed, conditions_file=conditions_file)
        console.print(f"video: [bold]{path}[/bold]")


@app.command()
@user_errors
def preview(
    task: str = typer.Option("close_box", help="Task name (see `sfbench list`)."),
    condition: Optional[str] = typer.Option(None, "--condition", "-c", help="Condition name [default: level0]."),
    level: Optional[int] = typer.Option(None, help="Shorthand: --level N is --condition levelN."),
    n: int = typer.Option(8, help="Episodes to show."),
    out: Path = typer.Option(Path("preview.png"), help="PNG to write."),
    seed: int = typer.Option(42, help="Rollout seed."),
    conditions_file: Optional[Path] = typer.Option(None, help="TOML file with more conditions."),
) -> None:
    """Write a grid of first frames under a condition (before/after frames for displacements)."""
    from robustbench_sf.preview import preview_grid

    path = preview_grid(task, resolve_condition_name(condition, level), n, out, seed=seed,
                        conditions_file=conditions_file)
    console.print(f"preview: [bold]{path}[/bold]")


def main() -> None:  # pragma: no cover
    sys.exit(app())
