"""`sfbench store ...`: compact a per-episode results store into the shipped reference layout."""
from __future__ import annotations

import time
from pathlib import Path
from typing import List, Optional

import typer

from robustbench_sf.cli.app import app, console, user_errors

store_app = typer.Typer(no_args_is_help=True, help="Results store maintenance (compaction for shipping).")
app.add_typer(store_app, name="store")


@store_app.command("compact")
@user_errors
def compact_cmd(
    results: Path = typer.Option(Path("results/runs"), help="Per-episode results store to read."),
    out: Path = typer.Option(Path("results/reference"), help="Compacted store to write (one parquet per task "
                             "+ manifest.json)."),
    task: List[str] = typer.Option([], "--task", help="Tasks to compact (repeatable) [default: every task]."),
    checkpoints: List[Path] = typer.Option([Path("checkpoints")], "--checkpoints",
                                           help="Directories searched for the checkpoint files the records name "
                                                "(for the manifest's training details; repeatable)."),
    conditions_file: Optional[Path] = typer.Option(None, help="TOML file with more conditions."),
) -> None:
    """Write the current records (one checkpoint per policy, current condition definitions) as
    one parquet file per task, and a manifest of what made each row."""
    from robustbench_sf.reference import compact

    t0 = time.perf_counter()
    manifest = compact(results, out, task or None, [p for p in checkpoints if p.is_dir()], conditions_file)
    for name, entry in sorted(manifest["tasks"].items()):
        if not task or name in task:
            console.print(f"{name}: {entry['episodes']} episodes, {len(entry['policies'])} policies -> "
                          f"{out / (name + '.parquet')}", markup=False, highlight=False)
    console.print(f"wrote {out / 'manifest.json'} in {time.perf_counter() - t0:.1f} s", markup=False, highlight=False)
