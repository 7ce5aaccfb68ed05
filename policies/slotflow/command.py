"""SlotFlow's own command, ``sfbench cfm-eval`` (registered in entry point group ``sfbench.commands``;
the core CLI knows nothing about it). Heavy imports happen when it runs, not when the CLI starts."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from robustbench_sf.cli.app import task_option
from robustbench_sf.errors import SfbenchError


def cfm_eval_cmd(
    task: str = task_option("Task name."),
    profile: str = typer.Option("quick", help="Profile of the default checkpoint."),
    checkpoint: Optional[Path] = typer.Option(None, help="A SlotFlow checkpoint or a CFM file "
                                              "[default: checkpoints/TASK/slotflow_PROFILE.safetensors]."),
    condition: List[str] = typer.Option([], "--condition", "-c", help="Conditions [default: all eight]."),
    episodes: int = typer.Option(3, help="Held-out expert episodes per condition."),
    every: int = typer.Option(10, help="Use every N-th control step's frame."),
    out: Path = typer.Option(Path("results/cfm_eval.png"), help="Overlay picture to write."),
    table_out: Optional[Path] = typer.Option(None, "--table", help="Also write the table (markdown) here."),
    conditions_file: Optional[Path] = typer.Option(None, help="TOML file with more conditions."),
) -> None:
    """The CFM on held-out frames per condition: mask IoU, centroid error (pixels), crop recall, overlays."""
    from robustbench_sf.policies.slotflow.evaluate import cfm_eval, to_markdown  # the SlotFlow plugin's own tool
    from robustbench_sf.protocol.conditions import builtin_conditions
    from robustbench_sf.train.training import default_checkpoint

    path = checkpoint or default_checkpoint(task, "slotflow", profile)
    if not Path(path).exists():
        raise SfbenchError(f"no checkpoint at {path}; make it with `sfbench train --task {task} --policy slotflow "
                           f"--profile {profile}`")
    rows = cfm_eval(task, path, condition or builtin_conditions(), episodes=episodes, every=every, picture=out,
                    conditions_file=str(conditions_file) if conditions_file else None)
    text = to_markdown(rows)
    from rich.console import Console
    console = Console()
    console.print(text, markup=False, highlight=False, soft_wrap=True)
    console.print(f"overlays: [bold]{out}[/bold]")
    if table_out:
        table_out.parent.mkdir(parents=True, exist_ok=True)
        table_out.write_text(text + "\n")
