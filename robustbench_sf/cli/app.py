"""The `sfbench` typer app and what every command module shares: the consoles, one-line errors
(exit 2), the exit code for recorded faults, and the global ``--protocol`` option. A leaf: it
imports no command module."""
from __future__ import annotations

import errno
import functools
import os
import sys
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.markup import escape

import robustbench_sf  # noqa: F401  (MUJOCO_GL=egl before anything imports mujoco)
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


def task_option(help: str = "Task name (see `sfbench list`).") -> typer.models.OptionInfo:
    """``--task``, defaulting to the current protocol's default task."""
    from robustbench_sf.protocol.definition import default_task

    return typer.Option(default_factory=default_task, show_default="the protocol's", help=help)


def results_option(help: str = "Results store directory.") -> typer.models.OptionInfo:
    """``--results``, defaulting to ``results/runs`` (``results/runs_<protocol>`` under any protocol
    but the default one: a variant's records never land in the paper's store)."""
    from robustbench_sf.protocol.definition import default_results

    return typer.Option(default_factory=default_results, show_default="results/runs[_PROTOCOL]", help=help)


def user_errors(fn):
    """Turn SfbenchError (bad input, missing or corrupt file) into one red line and exit code 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except SfbenchError as exc:
            err_console.print(f"[red]error:[/red] {escape(str(exc))}", highlight=False, soft_wrap=True)
            raise typer.Exit(2)
        except OSError as exc:
            if exc.errno not in FILE_ERRNOS:
                raise
            where = escape(f" {exc.filename}" if exc.filename else "")
            err_console.print(f"[red]error:[/red] cannot read or write{where}: {escape(exc.strerror or str(exc))}",
                              highlight=False, soft_wrap=True)
            raise typer.Exit(2)

    return wrapper


FILE_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EACCES, errno.EPERM, errno.EROFS, errno.EISDIR, errno.ENOTDIR,
               errno.ENAMETOOLONG, errno.EEXIST, errno.ENOENT, errno.EIO, errno.ELOOP}
"""File-system errors a command meets on a user's path (a full disk, a read-only or missing place):
one line and exit 2, like bad input; any other OSError is a bug and keeps its traceback."""


@app.callback()
def _options(protocol: Optional[str] = typer.Option(
        None, "--protocol", envvar="SFBENCH_PROTOCOL", show_envvar=True,
        help="The protocol (a registered name or a TOML file) every command takes its conditions, "
             "tables, profiles and comparisons from [default: the one sfbench ships].")) -> None:
    """Out-of-distribution robustness benchmark for visuomotor robot policies."""
    from robustbench_sf.protocol import definition as proto

    if protocol:
        try:
            proto.get(protocol)
        except SfbenchError as exc:
            err_console.print(f"[red]error:[/red] {escape(str(exc))}", highlight=False, soft_wrap=True)
            raise typer.Exit(2)
        os.environ[proto.ENV] = protocol  # spawned workers inherit it


def plugin_commands() -> None:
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


def main() -> None:  # pragma: no cover
    sys.exit(app())
