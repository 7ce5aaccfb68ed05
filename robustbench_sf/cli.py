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
from robustbench_sf.cli_args import (cap_workers, parse_config_overrides, parse_seeds,
                                    resolve_condition_name)
from robustbench_sf.errors import SfbenchError

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False, rich_markup_mode=None,
                  help="Out-of-distribution robustness benchmark for visuomotor robot policies.")
console = Console()
EXIT_FAULTS = 3
"""`sfbench run` exit code when any planned episode is a recorded fault (2 is bad input)."""


def emit(text: str, out: Path | None = None) -> None:
    """Print a Markdown/LaTeX/CSV block as is and, with ``out``, also write it there."""
    console.print(text, highlight=False, markup=False, soft_wrap=True)
    if out:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text + "\n")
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
    table = Table(title="policies")
    table.add_column("name", no_wrap=True)
    for col in ("steps", "T_h", "T_p", "n_action_steps", "kind"):
        table.add_column(col)
    for name, cls in POLICIES.items():
        info = cls.summary()
        table.add_row(name, str(info["steps"]), str(info["T_h"]), str(info["T_p"]), str(info["n_action_steps"]),
                      info["kind"])
    console.print(table)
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
    train_jitter: Optional[float] = typer.Option(None, help="Placement jitter half-width (m) "
                                                 "[default: the task's, 0.08]."),
) -> None:
    """Record scripted-expert demonstrations (successful episodes only) to a dataset directory."""
    from robustbench_sf.demos import generate_demos

    out = out or Path("data/demos") / task
    s = generate_demos(task, n, out, seed=seed, image_size=image_size, train_jitter=train_jitter)
    console.print(f"wrote {s['kept']} episodes ({s['steps']} steps, {s['discarded']} discarded) to "
                  f"[bold]{s['path']}[/bold]: {s['bytes'] / 1e6:.1f} MB in {s['seconds']:.1f} s")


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
    video: Optional[Path] = typer.Option(None, help="Also write episode 0 to this .mp4 or .gif file."),
) -> None:
    """Run the scripted expert and report its success rate (and optionally a video)."""
    from robustbench_sf.demos import expert_success

    if video and video.suffix not in (".mp4", ".gif"):
        raise SfbenchError(f"--video {video}: use a .mp4 or .gif file name")
    cond = resolve_condition_name(condition, level)
    res = expert_success(task, episodes, cond, perturbation, seed=seed, conditions_file=conditions_file)
    console.print(f"{task} ({res['condition']}): expert success {res['successes']}/{res['episodes']} = "
                  f"{100 * res['rate']:.0f}% (mean {res['mean_steps']:.0f} steps)")
    if video:
        from robustbench_sf.video import expert_video

        path, ok = expert_video(task, video, cond, perturbation, seed=seed, conditions_file=conditions_file)
        console.print(f"video of episode 0 ({'success' if ok else 'failure'}): [bold]{path}[/bold]")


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


@app.command()
@user_errors
def train(
    task: str = typer.Option("close_box", help="Task name."),
    policy: str = typer.Option("a2a", help="Policy name (see `sfbench list`)."),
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
    from robustbench_sf.training import plot_losses, train_policy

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
    """Time act() per policy (median, p90) and print the ratio to A2A, as in the paper's table."""
    from robustbench_sf.latency import measure_latency
    from robustbench_sf.training import trainable_policies

    rows = measure_latency(policy or trainable_policies(ablations=False), profile, repeats, threads=threads)
    table = Table(title=f"act() latency, profile {profile}, {rows[0]['threads']} threads")
    for col in ("policy", "steps", "median ms", "p90 ms", "x A2A", "params (M)"):
        table.add_column(col)
    for r in rows:
        table.add_row(r["policy"], str(r["steps"]), f"{r['median_ms']:.1f}", f"{r['p90_ms']:.1f}",
                      f"{r['x_a2a']:.2f}", f"{r['params_M']:.1f}")
    console.print(table)


def trained_policies(task: str, profile: str) -> list[str]:
    """Policies with a checkpoint for ``task`` under the profile's default paths."""
    from robustbench_sf.training import default_checkpoint, trainable_policies

    return [p for p in trainable_policies() if default_checkpoint(task, p, profile).exists()]


@app.command()
@user_errors
def run(
    task: str = typer.Option("close_box", help="Task name."),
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
    results: Path = typer.Option(Path("results/runs"), help="Results store directory."),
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
    until_decided: Optional[str] = typer.Option(None, help="A:B: per condition, stop as soon as an anytime-valid "
                                                "paired test (e-process) decides which is better; --episodes is "
                                                "the cap per seed."),
    until_halfwidth: Optional[float] = typer.Option(None, help="W: per condition, stop once every policy's "
                                                    "anytime-valid 95 % interval is at most W wide on each side."),
    alpha: float = typer.Option(0.05, help="Error rate of --until-decided / --until-halfwidth."),
) -> None:
    """Evaluate policies on a task under conditions; resumes, skipping episodes already stored.
    Exit code 0: every planned episode has a record without a fault; 3: some episodes are
    recorded faults (policy crashed, hung, leaked, raised or returned bad actions); 2: bad input."""
    from robustbench_sf.profiles import get_profile
    from robustbench_sf.runner import RunSpec
    from robustbench_sf.runner import run as run_spec

    get_profile(profile)
    conds = list(dict.fromkeys([f"level{n}" for n in level] + list(condition))) or ["level0"]  # -c level0 --level 0
    policies = list(dict.fromkeys(policy)) or trained_policies(task, profile)
    if checkpoint and len(policies) != 1:
        raise SfbenchError("--checkpoint needs exactly one --policy")
    if train_missing:
        from robustbench_sf.training import checkpoint_path
        from robustbench_sf.training import train_policy
        for name in policies:
            try:
                checkpoint_path(name, task, profile, checkpoint)
            except SfbenchError:
                train_policy(name, task, profile)
    seed_list, note = parse_seeds(seeds)
    if backend == "local":
        workers, cap = cap_workers(workers)
        note = "; ".join(n for n in (note, cap) if n) or None
    if note:
        err_console.print(f"[yellow]note:[/yellow] {note}", highlight=False, soft_wrap=True)
    if checkpoint is not None and checkpoint.is_dir():
        raise SfbenchError(f"--checkpoint {checkpoint} is a directory, not a checkpoint file")
    checkpoints = {policies[0]: str(checkpoint)} if checkpoint else {}
    if "remote" in policies:
        if backend == "ray":
            raise SfbenchError("--policy remote runs with the local backend (its --address is the policy server's)")
        checkpoints["remote"] = address or ""
        address = None
    spec = RunSpec(task, tuple(conds), tuple(policies), tuple(seed_list), episodes, profile,
                   checkpoints, str(results), record,
                   str(conditions_file) if conditions_file else None, fail_fast, allow_partial,
                   episode_timeout=episode_timeout, worker_memory_mb=worker_memory, retry_faults=retry_faults,
                   video_format=video_format, batch=batch, device=device)
    from robustbench_sf.runner import plan
    if until_decided or until_halfwidth is not None:
        return _run_adaptive(spec, workers, backend, address, until_decided, until_halfwidth, alpha)
    if json_out is not None:  # a device node, FIFO or directory at --json: one line before anything runs
        from robustbench_sf.atomic import replace_target
        replace_target(json_out)
        if json_out.parent.exists() and not json_out.parent.is_dir():
            raise SfbenchError(f"--json {json_out}: {json_out.parent} is a file, not a directory")
    jobs = plan(spec) if json_out is not None else None  # bad input fails here, before any summary
    try:
        out = run_spec(spec, workers=workers, backend=backend, address=address)
    finally:  # a --fail-fast stop still leaves the summary of what ran
        if jobs is not None:
            from robustbench_sf.run_summary import write_run_summary
            console.print(f"summary: [bold]{write_run_summary(spec, jobs, json_out)}[/bold]")
    console.print(f"{out['ran']} episodes run, {out['skipped']} already in {results}, {out['failures']} faults"
                  + (f" ({out['faults_recorded']} more recorded before; --retry-faults re-runs them)"
                     if out["faults_recorded"] else "")
                  + (f"; {out['corrupt']} corrupt records moved to {results}/.corrupt and re-run"
                     if out["corrupt"] else "")
                  + (f"; {out['claimed_elsewhere']} being run by another sfbench run on this store"
                     " (rerun later to check they landed)" if out["claimed_elsewhere"] else "")
                  + (f"; {out['done_elsewhere']} finished by another run meanwhile" if out["done_elsewhere"] else ""),
                  soft_wrap=True)
    for (pol, cond), rate in sorted(out["success"].items()):
        console.print(f"  {pol:12s} {cond:14s} success {100 * rate:.0f}% (this run)")
    for what, n in out["faults"].items():
        err_console.print(f"[yellow]fault[/yellow] x{n} {what}", highlight=False, soft_wrap=True)
    if out["failures"] or out["faults_recorded"]:
        raise typer.Exit(EXIT_FAULTS)


def _run_adaptive(spec, workers: int, backend: str, address: Optional[str], until_decided: Optional[str],
                  until_halfwidth: Optional[float], alpha: float) -> None:
    from robustbench_sf.adaptive import describe, parse_pair, run_adaptive
    from robustbench_sf.runner import plan
    from robustbench_sf.runner import run as run_spec

    plan(spec)  # bad input: one line before anything runs
    pair = parse_pair(until_decided) if until_decided else None
    outcomes = run_adaptive(spec, run_spec, pair, until_halfwidth, alpha, workers=workers, backend=backend,
                            address=address)
    for out in outcomes:
        console.print(describe(out), markup=False, highlight=False, soft_wrap=True)


@app.command()
@user_errors
def reproduce(
    task: str = typer.Option("close_box", help="Task name."),
    profile: str = typer.Option("quick", help="Budget profile: test, quick or paper."),
    policy: List[str] = typer.Option([], "--policy", help="Policies [default: the six methods and a2a_blind, "
                                     "plus any installed trainable plugin]."),
    condition: List[str] = typer.Option([], "--condition", "-c", help="Conditions [default: all eight]."),
    episodes: Optional[int] = typer.Option(None, help="Episodes per seed [default: the profile's]."),
    workers: int = typer.Option(1, help="Parallel evaluation workers."),
    results: Path = typer.Option(Path("results/runs"), help="Results store directory."),
    out_dir: Path = typer.Option(Path("results"), help="Where the tables and the plot go."),
    all_tasks: bool = typer.Option(False, help="The paper's three tasks, one after the other (ignores --task; "
                                   "a plugin's tasks run with --task)."),
    batch: int = typer.Option(10, help="Episodes each evaluation worker steps in lockstep (see `run --batch`)."),
    train_jobs: int = typer.Option(1, help="Training jobs at a time (spawned processes, one thread each)."),
) -> None:
    """demos -> train every baseline -> run every condition -> tables + plot; resumable at every stage."""
    from robustbench_sf.registry import TASKS
    from robustbench_sf.reproduce import reproduce as run_all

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
    task: str = typer.Option("close_box", help="Task name."),
    results: Path = typer.Option(Path("results/runs"), help="Results store directory."),
    out: Path = typer.Option(Path("success.png"), help="PNG to write."),
    kind: str = typer.Option("success", help="success (bars per condition) or recovery (success vs displacement)."),
) -> None:
    """Grouped bars: success per condition per policy, with Wilson intervals; or the recovery curve."""
    from robustbench_sf.conditions import read_current
    from robustbench_sf.plots import plot_recovery, plot_success

    plots = {"success": plot_success, "recovery": plot_recovery}
    if kind not in plots:
        raise SfbenchError(f"unknown --kind '{kind}'; valid: {', '.join(plots)}")
    frame, _ = read_current(results, task=task)
    if frame.empty:
        raise SfbenchError(f"no records for task '{task}' in {results}")
    console.print(f"plot: [bold]{plots[kind](frame, task, out)}[/bold]")


def main() -> None:  # pragma: no cover
    sys.exit(app())


from robustbench_sf import cli_analysis, cli_serve, cli_store, cli_sweep, cli_tables  # noqa: E402,F401  (commands)


def _plugin_commands() -> None:
    """Commands plugins register in entry point group ``sfbench.commands`` (name -> a typer command
    function; e.g. SlotFlow's ``cfm-eval``). A plugin command that fails to load is a warning."""
    from importlib.metadata import entry_points

    for ep in entry_points(group="sfbench.commands"):
        if any(c.name == ep.name for c in app.registered_commands):
            continue
        try:
            app.command(ep.name)(user_errors(ep.load()))
        except Exception as exc:  # noqa: BLE001  (one broken plugin must not take the CLI down)
            err_console.print(f"[yellow]warning:[/yellow] command plugin '{ep.name}' ({ep.value}) failed to load: "
                              f"{exc}")


_plugin_commands()

if __name__ == "__main__":  # python -m robustbench_sf.cli
    # Run as a script this file is module ``__main__``, a second copy: the command modules above
    # registered on ``robustbench_sf.cli.app``, so that is the app to run.
    from robustbench_sf.cli import main as _main

    _main()
