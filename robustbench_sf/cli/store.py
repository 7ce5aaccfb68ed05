"""`sfbench store ...`: compact a per-episode results store into the shipped reference layout,
declare what made rows trained before the training log recorded it, and verify a compacted store
against its manifest's digests."""
from __future__ import annotations

import time
from pathlib import Path
from typing import List, Optional

import typer

from robustbench_sf.cli.app import app, console, results_option, user_errors

store_app = typer.Typer(no_args_is_help=True, help="Results store maintenance (compaction for shipping).")
app.add_typer(store_app, name="store")


@store_app.command("compact")
@user_errors
def compact_cmd(
    results: Path = results_option("Per-episode results store to read."),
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
    from robustbench_sf.analysis.reference import compact

    t0 = time.perf_counter()
    notes: list[str] = []
    manifest = compact(results, out, task or None, [p for p in checkpoints if p.is_dir()], conditions_file, notes)
    for line in notes:
        console.print(line, markup=False, highlight=False, style="dim")
    for name, entry in sorted(manifest["tasks"].items()):
        if not task or name in task:
            console.print(f"{name}: {entry['episodes']} episodes, {len(entry['policies'])} policies -> "
                          f"{out / (name + '.parquet')}", markup=False, highlight=False)
    console.print(f"wrote {out / 'manifest.json'} in {time.perf_counter() - t0:.1f} s", markup=False, highlight=False)


@store_app.command("declare")
@user_errors
def declare_cmd(
    task: str = typer.Option(..., help="Task of the rows."),
    policy: List[str] = typer.Option(..., "--policy", help="Rows (policies) the declaration is for (repeatable)."),
    commit: str = typer.Option(..., help="The commit whose code trained the checkpoints (7-40 hex digits)."),
    evidence: str = typer.Option(..., help="How the commit and CPU are known (shown on the page)."),
    cpu: Optional[str] = typer.Option(None, help="CPU model that trained them [default: not recorded]."),
    threads: Optional[int] = typer.Option(None, help="Torch threads the training used."),
    out: Path = typer.Option(Path("results/reference"), help="Compacted store whose manifest is written."),
) -> None:
    """Say what made rows whose training log predates its machine and commit fields. The pages
    mark these rows 'declared, not logged'; a later compaction keeps the declaration while the
    row's checkpoint is the same."""
    from robustbench_sf.analysis.reference import declare

    declare(out, task, policy, commit, cpu, threads, evidence)
    console.print(f"{task}: declared {', '.join(policy)} trained at {commit[:7]} on {cpu or 'a CPU not recorded'} "
                  f"-> {out / 'manifest.json'}", markup=False, highlight=False)


@store_app.command("verify")
@user_errors
def verify_cmd(
    results: Path = typer.Option(Path("results/reference"), help="Compacted store to check."),
) -> None:
    """Check a compacted store's records against the digests its manifest sealed (every cell's
    success, steps and trajectory digest); one line naming the first cell that disagrees."""
    from robustbench_sf.errors import SfbenchError
    from robustbench_sf.store.digest import verify_store
    from robustbench_sf.store.manifest import read_manifest

    manifest = read_manifest(results)
    if manifest is None:
        raise SfbenchError(f"{results} has no manifest.json: only a compacted store (sfbench store compact) is sealed")
    cells = verify_store(results, manifest)
    if not cells:
        raise SfbenchError(f"{results}: its manifest seals no cell (compacted before digests; compact it again)")
    console.print(f"{results}: {cells} cells of {len(manifest['tasks'])} tasks match their manifest digests",
                  markup=False, highlight=False)
