"""`sfbench run`: evaluate policies under conditions into the results store."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from robustbench_sf.cli.app import EXIT_FAULTS, app, console, err_console, results_option, task_option, user_errors
from robustbench_sf.cli.args import cap_workers, parse_seeds
from robustbench_sf.errors import SfbenchError


@app.command()
@user_errors
def run(
    task: str = task_option("Task name."),
    level: List[int] = typer.Option([], "--level", help="Level N = condition levelN (repeatable)."),
    condition: List[str] = typer.Option([], "--condition", "-c", help="Condition name (repeatable)."),
    policy: List[str] = typer.Option([], "--policy", help="Policy (repeatable) [default: every trained one]."),
    seeds: str = typer.Option("42,43,44", help="Comma-separated rollout seeds."),
    episodes: int = typer.Option(50, help="Episodes per seed."),
    workers: int = typer.Option(1, help="Parallel worker processes (local) or CPUs of a local Ray instance."),
    backend: str = typer.Option("local", help="local (processes on this machine) or ray."),
    address: Optional[str] = typer.Option(None, help="Ray cluster address (with --backend ray), or the HOST:PORT "
                                          "of a policy server (with --policy remote)."),
    checkpoint: Optional[Path] = typer.Option(None, help="Checkpoint (with a single --policy)."),
    record: int = typer.Option(0, help="Rollout videos per (policy, condition), under RESULTS/../videos."),
    video_format: str = typer.Option("mp4", help="mp4 or gif (for --record)."),
    results: Path = results_option(),
    profile: str = typer.Option("quick", help="Profile of the default checkpoints and --train-missing."),
    train_missing: bool = typer.Option(False, help="Train policies that have no checkpoint yet."),
    fail_fast: bool = typer.Option(False, help="Stop at the first failed episode with a fault."),
    allow_partial: bool = typer.Option(False, help="Evaluate half-trained checkpoints (refused by default)."),
    conditions_file: Optional[Path] = typer.Option(None, help="TOML file with more conditions."),
    episode_timeout: Optional[float] = typer.Option(None, help="Seconds an episode may take before it is a "
                                                    "recorded fault [default: 60 + 2 per horizon step; 0 = none]."),
    worker_memory: Optional[float] = typer.Option(None, help="MB a worker may grow to before its episode is a "
                                                  "recorded fault [default: 80% of RAM / workers; 0 = none]."),
    retry_faults: bool = typer.Option(False, help="Re-run episodes recorded as faults (crash, timeout, memory)."),
    batch: int = typer.Option(10, help="Episodes each worker steps in lockstep, one batched policy call per "
                              "round (policies that batch; records note it; 1 = one at a time)."),
    device: str = typer.Option("cpu", help="cpu or cuda: where trained policies run."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Also write the run's summary here (per cell: "
                                            "success, Wilson 95 % interval, n, every episode; config, versions)."),
    until_decided: Optional[str] = typer.Option(None, help="A:B: per condition, stop as soon as a group "
                                                "sequential paired test decides which is better (or that no "
                                                "decision is in reach); --episodes per seed is its cap."),
    until_halfwidth: Optional[float] = typer.Option(None, help="W: per condition, stop once every policy's "
                                                    "anytime-valid 95 % interval is at most W wide on each side."),
    alpha: float = typer.Option(0.05, help="Error rate of --until-decided / --until-halfwidth."),
    action_steps: List[str] = typer.Option([], "--action-steps", help="POLICY=N: execute N actions of each "
                                           "predicted chunk before re-planning, instead of the policy's own "
                                           "n_action_steps (repeatable; records key it: never pooled)."),
) -> None:
    """Evaluate policies on a task under conditions; resumes, skipping episodes already stored.
    Exit code 0: every planned episode has a record without a fault; 3: some episodes are
    recorded faults (policy crashed, hung, leaked, raised or returned bad actions); 2: bad input."""
    from robustbench_sf.run.execute import RunRequest, account, prepare
    from robustbench_sf.run.runner import plan
    from robustbench_sf.run.runner import run as run_spec

    if record < 0:
        raise SfbenchError(f"--record must be 0 or more videos per (policy, condition), got {record}")
    if json_out is not None and (until_decided or until_halfwidth is not None):
        raise SfbenchError("--json writes one run's summary; with --until-decided / --until-halfwidth the run "
                           "is several rounds: read the store with `sfbench table` instead")
    seed_list, note = parse_seeds(seeds)
    if backend == "local":
        workers, cap = cap_workers(workers)
        note = "; ".join(n for n in (note, cap) if n) or None
    if note:
        err_console.print(f"[yellow]note:[/yellow] {note}", highlight=False, soft_wrap=True)
    options = dict(results=str(results), record=record, conditions_file=str(conditions_file) if conditions_file
                   else None, action_steps=_action_steps(action_steps),
                   fail_fast=fail_fast, allow_partial=allow_partial, episode_timeout=episode_timeout,
                   worker_memory_mb=worker_memory, retry_faults=retry_faults, video_format=video_format, batch=batch,
                   device=device)
    spec, address = prepare(RunRequest(task, level, condition, policy, seed_list, episodes, profile, checkpoint,
                                       backend, address, train_missing, options))
    if until_decided or until_halfwidth is not None:
        return _run_adaptive(spec, workers, backend, address, until_decided, until_halfwidth, alpha)
    if json_out is not None:  # a device node, FIFO or directory at --json: one line before anything runs
        from robustbench_sf.util.atomic import replace_target
        replace_target(json_out)
        if json_out.parent.exists() and not json_out.parent.is_dir():
            raise SfbenchError(f"--json {json_out}: {json_out.parent} is a file, not a directory")
    jobs = plan(spec)  # bad input fails here, before any summary; the run uses this plan
    try:
        out = run_spec(spec, workers=workers, backend=backend, address=address, jobs=jobs)
    finally:  # a --fail-fast stop still leaves the summary of what ran
        if json_out is not None:
            from robustbench_sf.run.summary import write_run_summary
            console.print(f"summary: [bold]{write_run_summary(spec, jobs, json_out)}[/bold]")
    for stream, line in account(out, results):
        if stream == "fault":
            err_console.print(f"[yellow]fault[/yellow] {line}", highlight=False, soft_wrap=True)
        else:
            console.print(line, soft_wrap=True, markup=False, highlight=False)
    if out["failures"] or out["faults_recorded"]:
        raise typer.Exit(EXIT_FAULTS)


def _action_steps(items: List[str]) -> dict:
    """["a2a=4"] -> {"a2a": 4}; one line for anything that is not POLICY=whole number."""
    from robustbench_sf.cli.args import parse_pairs

    out = {}
    for name, value in parse_pairs(items, "--action-steps"):
        try:
            out[name] = int(value)
        except ValueError:
            raise SfbenchError(f"--action-steps {name}={value}: N must be a whole number of actions") from None
    return out


def _run_adaptive(spec, workers: int, backend: str, address: Optional[str], until_decided: Optional[str],
                  until_halfwidth: Optional[float], alpha: float) -> None:
    from robustbench_sf.run.adaptive import describe, parse_pair, run_adaptive
    from robustbench_sf.run.runner import plan
    from robustbench_sf.run.runner import run as run_spec

    jobs = plan(spec)  # bad input: one line before anything runs
    pair = parse_pair(until_decided) if until_decided else None
    record_names = {j.source or j.policy: j.policy for j in jobs}  # a pkg.mod:Class is keyed by its own name
    outcomes = run_adaptive(spec, run_spec, pair, until_halfwidth, alpha, workers=workers, backend=backend,
                            address=address, record_names=record_names)
    faulted = 0
    for out in outcomes:
        console.print(describe(out), markup=False, highlight=False, soft_wrap=True)
        for reason, count in sorted(out.get("faults", {}).items()):
            err_console.print(f"[yellow]fault[/yellow] {reason} ({count} episodes)", highlight=False, soft_wrap=True)
            faulted += count
    if faulted:
        raise typer.Exit(EXIT_FAULTS)
