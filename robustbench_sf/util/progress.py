"""The one progress display every long command uses (None when disabled).

On a terminal: a rich bar (description, bar, done/total or % and speed, ETA, free-text ``info``).
When stderr is not a terminal (``nohup ... > log``, CI): ``LogProgress``, plain lines at most every
``LOG_EVERY_S`` seconds and at 100 %, so a log you tail stays readable.
"""
from __future__ import annotations

import sys
import time

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TaskProgressColumn, TextColumn, TimeRemainingColumn

LOG_EVERY_S = 30.0


def progress_bar(enabled: bool, speed: bool = False):
    """A rich ``Progress`` on a terminal, a ``LogProgress`` otherwise; None if not ``enabled``."""
    if not enabled:
        return None
    if not sys.stderr.isatty():
        return LogProgress()
    count = TaskProgressColumn(show_speed=True) if speed else MofNCompleteColumn()
    return Progress(TextColumn("[bold]{task.description}"), BarColumn(), count, TimeRemainingColumn(),
                    TextColumn("{task.fields[info]}"))


class LogProgress:
    """The subset of ``rich.progress.Progress`` sfbench uses, printing lines such as
    ``episodes 120/480 (25%) 0.51/s ETA 11m46s | a2a/level0 57/120`` to stderr."""

    def __init__(self, every_s: float = LOG_EVERY_S, stream=None):
        self.every_s, self.stream = every_s, stream or sys.stderr
        self.tasks: dict[int, dict] = {}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()

    def start(self) -> None:
        return None

    def stop(self) -> None:
        for job in self.tasks:
            if not self.tasks[job]["final"]:
                self._print(job)

    def add_task(self, description: str, total: float | None = None, completed: float = 0.0, **fields) -> int:
        """A job that starts at ``completed`` (a resumed run's done part): its rate and ETA count only
        what this process advances."""
        job = len(self.tasks)
        now = time.monotonic()
        self.tasks[job] = {"description": description, "total": total, "completed": float(completed),
                           "base": float(completed), "fields": fields, "start": now, "printed": now,
                           "final": False}
        return job

    def update(self, job: int, advance: float | None = None, completed: float | None = None, **fields) -> None:
        t = self.tasks[job]
        if completed is not None:
            t["completed"] = completed
        if advance:
            t["completed"] += advance
        t["fields"].update(fields)
        done = t["total"] is not None and t["completed"] >= t["total"]
        if done or time.monotonic() - t["printed"] >= self.every_s:
            self._print(job)
            t["final"] = done

    def _print(self, job: int) -> None:
        t = self.tasks[job]
        now = time.monotonic()
        t["printed"] = now
        rate = (t["completed"] - t["base"]) / max(now - t["start"], 1e-9)
        line = f"{t['description']} {t['completed']:.0f}"
        if t["total"]:
            line += f"/{t['total']:.0f} ({100 * t['completed'] / t['total']:.0f}%)"
            if rate > 0 and t["completed"] < t["total"]:
                line += f" {rate:.2f}/s ETA {_duration((t['total'] - t['completed']) / rate)}"
        info = t["fields"].get("info")
        print(line + (f" | {info}" if info else ""), file=self.stream, flush=True)


class CountBar:
    """One counting bar (``total`` units, an info line); does nothing when disabled or empty."""

    def __init__(self, label: str, total: int, enabled: bool):
        self.progress = progress_bar(enabled and total > 0)
        if self.progress:
            self.progress.start()
            self.job = self.progress.add_task(label, total=total, info="")

    def advance(self, info: str) -> None:
        if self.progress:
            self.progress.update(self.job, advance=1, info=info)

    def close(self) -> None:
        if self.progress:
            self.progress.stop()


def _duration(seconds: float) -> str:
    m, s = divmod(int(seconds), 60)
    h, m = divmod(m, 60)
    return f"{h}h{m:02d}m" if h else f"{m}m{s:02d}s"
