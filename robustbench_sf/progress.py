"""The one rich progress-bar layout every long command uses (None when disabled)."""
from __future__ import annotations

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TaskProgressColumn, TextColumn, TimeRemainingColumn


def progress_bar(enabled: bool, speed: bool = False) -> Progress | None:
    """description, bar, done/total (or % and speed), ETA, and a free-text ``info`` field."""
    if not enabled:
        return None
    count = TaskProgressColumn(show_speed=True) if speed else MofNCompleteColumn()
    return Progress(TextColumn("[bold]{task.description}"), BarColumn(), count, TimeRemainingColumn(),
                    TextColumn("{task.fields[info]}"))
