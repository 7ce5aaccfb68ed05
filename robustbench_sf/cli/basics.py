"""`sfbench list`, `demos`, `expert`, `preview`: what is registered, expert demos and checks."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer
from rich.table import Table

from robustbench_sf.cli.app import app, console, err_console, task_option, user_errors
from robustbench_sf.cli.args import cap_workers, resolve_condition_name
from robustbench_sf.errors import SfbenchError


@app.command("list")
@user_errors
def list_cmd() -> None:
    """Show the registered tasks, perturbations and policies (names are never cut, even when piped)."""
    from robustbench_sf.registry import PERTURBATIONS, POLICIES, TASKS

    def name_column(table, names) -> None:
        table.add_column("name", no_wrap=True, min_width=max((len(n) for n in names), default=4))

    table = Table(title="tasks")
    name_column(table, TASKS.names())
    for col in ("target object", "horizon", "image", "camera", "nominal xy (m)", "workspace (m)"):
        table.add_column(col, overflow="fold")
    for name, cls in TASKS.items():
        c = cls.config_cls()
        table.add_row(name, cls.target_object, str(c.horizon), f"{c.image_size}px", c.camera,
                      f"{c.nominal_xy} +-{c.train_jitter}", str(c.workspace))
    console.print(table)
    table = Table(title="perturbations")
    name_column(table, PERTURBATIONS.names())
    table.add_column("parameters", overflow="fold")
    table.add_column("what it does", overflow="fold")
    for name, cls in PERTURBATIONS.items():
        table.add_row(name, str(cls().params()), " ".join((cls.__doc__ or "").split()))
    console.print(table)
    from robustbench_sf.protocol.conditions import all_conditions

    table = Table(title="conditions")
    name_column(table, list(all_conditions()))
    for col in ("what", "perturbations"):
        table.add_column(col, overflow="fold")
    for name, cond in all_conditions().items():
        table.add_row(name, cond.description, cond.summary())
    console.print(table)
    table = Table(title="policies")
    name_column(table, POLICIES.names())
    for col in ("steps", "T_h", "T_p", "n_action_steps", "kind"):
        table.add_column(col, overflow="fold")
    for name, cls in POLICIES.items():
        info = cls.summary()
        table.add_row(name, str(info["steps"]), str(info["T_h"]), str(info["T_p"]), str(info["n_action_steps"]),
                      info["kind"])
    console.print(table)
    from robustbench_sf.protocol.definition import current, protocols

    table = Table(title="protocols (sfbench --protocol NAME)")
    registry = protocols()
    name_column(table, registry.names())
    for col in ("what", "in use"):
        table.add_column(col, overflow="fold")
    for name, proto in registry.items():
        what = proto.description + (f" (a variant of {proto.variant_of})" if proto.variant_of else "")
        table.add_row(name, what, "yes" if name == current().name else "")
    console.print(table)
    for registry in (TASKS, PERTURBATIONS, POLICIES):
        for name, error in registry.load_errors.items():
            err_console.print(f"[yellow]warning:[/yellow] {registry.kind} plugin '{name}' failed to load: {error}")


@app.command()
@user_errors
def demos(
    task: str = task_option("Task name (see `sfbench list`)."),
    n: int = typer.Option(99, help="Successful expert episodes to keep."),
    out: Optional[Path] = typer.Option(None, help="Dataset directory [default: data/demos/TASK]."),
    seed: int = typer.Option(0, help="Seed of the demo scenes."),
    image_size: Optional[int] = typer.Option(None, help="Camera side in pixels [default: the task's]."),
    train_jitter: Optional[float] = typer.Option(None, help="Placement jitter half-width (m) "
                                                 "[default: the task's, 0.08]."),
    workers: int = typer.Option(1, help="Processes recording episodes side by side (the dataset is the same)."),
    condition: Optional[str] = typer.Option(None, help="Record the demos under this condition's perturbations "
                                            "(a protocol variant; default: unperturbed)."),
    conditions_file: Optional[Path] = typer.Option(None, help="TOML file of extra conditions."),
) -> None:
    """Record scripted-expert demonstrations (successful episodes only) to a dataset directory."""
    from robustbench_sf.train.demos import generate_demos

    out = out or Path("data/demos") / task
    workers, cap = cap_workers(workers)
    if cap:
        err_console.print(f"[yellow]note:[/yellow] {cap}", highlight=False, soft_wrap=True)
    s = generate_demos(task, n, out, seed=seed, image_size=image_size, train_jitter=train_jitter, workers=workers,
                       condition=condition, conditions_file=str(conditions_file) if conditions_file else None)
    console.print(f"wrote {s['kept']} episodes ({s['steps']} steps, {s['discarded']} discarded) to "
                  f"[bold]{s['path']}[/bold]: {s['bytes'] / 1e6:.1f} MB in {s['seconds']:.1f} s")


@app.command()
@user_errors
def expert(
    task: str = task_option("Task name (see `sfbench list`)."),
    episodes: int = typer.Option(50, help="Seeded episodes to run."),
    condition: Optional[str] = typer.Option(None, "--condition", "-c",
                                            help="Condition name [default: the protocol's]."),
    level: Optional[int] = typer.Option(None, help="Shorthand: --level N is --condition levelN."),
    perturbation: List[str] = typer.Option([], "--perturbation", "-p", help="Extra perturbation (repeatable)."),
    conditions_file: Optional[Path] = typer.Option(None, help="TOML file with more conditions."),
    seed: int = typer.Option(42, help="Rollout seed."),
    video: Optional[Path] = typer.Option(None, help="Also write episode 0 to this .mp4 or .gif file."),
) -> None:
    """Run the scripted expert and report its success rate (and optionally a video)."""
    from robustbench_sf.train.demos import expert_success

    if video and video.suffix not in (".mp4", ".gif"):
        raise SfbenchError(f"--video {video}: use a .mp4 or .gif file name")
    cond = resolve_condition_name(condition, level)
    res = expert_success(task, episodes, cond, perturbation, seed=seed, conditions_file=conditions_file)
    console.print(f"{task} ({res['condition']}): expert success {res['successes']}/{res['episodes']} = "
                  f"{100 * res['rate']:.0f}% (mean {res['mean_steps']:.0f} steps)")
    if video:
        from robustbench_sf.train.video import expert_video

        path, ok = expert_video(task, video, cond, perturbation, seed=seed, conditions_file=conditions_file)
        console.print(f"video of episode 0 ({'success' if ok else 'failure'}): [bold]{path}[/bold]")


@app.command()
@user_errors
def preview(
    task: str = task_option("Task name (see `sfbench list`)."),
    condition: Optional[str] = typer.Option(None, "--condition", "-c",
                                            help="Condition name [default: the protocol's]."),
    level: Optional[int] = typer.Option(None, help="Shorthand: --level N is --condition levelN."),
    n: int = typer.Option(8, help="Episodes to show."),
    out: Path = typer.Option(Path("preview.png"), help="PNG to write."),
    seed: int = typer.Option(42, help="Rollout seed."),
    conditions_file: Optional[Path] = typer.Option(None, help="TOML file with more conditions."),
) -> None:
    """Write a grid of first frames under a condition (before/after frames for displacements)."""
    from robustbench_sf.tools.preview import preview_grid

    path = preview_grid(task, resolve_condition_name(condition, level), n, out, seed=seed,
                        conditions_file=conditions_file)
    console.print(f"preview: [bold]{path}[/bold]")
