"""`sfbench train` and `sfbench latency`."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer
from rich.table import Table

from robustbench_sf.cli.app import app, console, task_option, user_errors
from robustbench_sf.cli.args import parse_config_overrides
from robustbench_sf.protocol.definition import current


@app.command()
@user_errors
def train(
    task: str = task_option("Task name."),
    policy: Optional[str] = typer.Option(None,
                                         help="Policy name (see `sfbench list`) [default: the protocol's first]."),
    profile: str = typer.Option("quick", help="Budget profile: test, quick or paper."),
    epochs: Optional[int] = typer.Option(None, help="Override the profile's epochs."),
    device: str = typer.Option("cpu", help="cpu or cuda."),
    out: Optional[Path] = typer.Option(None, help="Checkpoint path "
                                       "[default: checkpoints/TASK/POLICY_PROFILE.safetensors]."),
    data: Optional[Path] = typer.Option(None, help="Demo dataset [default: data/demos/TASK_PROFILE, generated "
                                        "if missing; a new path is generated, an existing one must be a dataset]."),
    plot: Optional[Path] = typer.Option(None, help="Also plot the loss curve to this PNG."),
    fresh: bool = typer.Option(False, help="Ignore an interrupted run's state and start over."),
    set_: List[str] = typer.Option([], "--set", help="Policy config field, KEY=VALUE (repeatable), e.g. "
                                   "--set backbone=dinov3 --set backbone_weights=/models/dinov3-vits16"),
) -> None:
    """Train a policy on a task's demos (resumes an interrupted run unless --fresh)."""
    from robustbench_sf.train.training import plot_losses, train_policy
    from robustbench_sf.util.inputs import IMAGE_SUFFIXES, output_file

    policy = policy or current().policies[0]
    output_file(plot, "--plot", IMAGE_SUFFIXES)  # before training, not after it
    path = train_policy(policy, task, profile, epochs=epochs, device=device, out=out, data=data, resume=not fresh,
                        **parse_config_overrides(policy, set_))
    console.print(f"checkpoint: [bold]{path}[/bold]")
    if plot:
        console.print(f"loss curve: [bold]{plot_losses(path.with_name(path.stem + '.log.jsonl'), plot)}[/bold]")


@app.command()
@user_errors
def latency(
    policy: List[str] = typer.Option([], "--policy", help="Policies to time (repeatable) [default: every trainable]."),
    profile: str = typer.Option("quick", help="Profile (image size, encoder, widths)."),
    repeats: int = typer.Option(20, help="Timed act() calls per policy, after 3 warm-up calls."),
    threads: Optional[int] = typer.Option(None, help="torch threads [default: torch's]."),
) -> None:
    """Time act() per policy (median, p90) and print the ratio to the protocol's latency baseline."""
    from robustbench_sf.protocol.definition import current
    from robustbench_sf.tools.latency import measure_latency
    from robustbench_sf.train.training import trainable_policies

    rows = measure_latency(policy or trainable_policies(ablations=False), profile, repeats, threads=threads)
    table = Table(title=f"act() latency, profile {profile}, {rows[0]['threads']} threads")
    for col in ("policy", "steps", "median ms", "p90 ms", f"x {current().latency_baseline}", "params (M)"):
        table.add_column(col)
    for r in rows:
        table.add_row(r["policy"], str(r["steps"]), f"{r['median_ms']:.1f}", f"{r['p90_ms']:.1f}",
                      f"{r['x_baseline']:.2f}", f"{r['params_M']:.1f}")
    console.print(table)
