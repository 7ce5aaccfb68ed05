"""Checks of values and files a user hands sfbench, each a one-line SfbenchError naming the input."""
from __future__ import annotations

import math
import os
import stat
from pathlib import Path

from robustbench_sf.errors import SfbenchError

MAX_TEXT_BYTES = 16 * 2**20
"""A TOML file larger than this is not a conditions or protocol file (``/dev/zero``, a log, ...)."""
IMAGE_SIZE = (8, 480)
"""Camera sides (pixels) the offscreen renderer can draw (MuJoCo's default offscreen buffer is 640 x 480)."""


def regular_file(path: str | Path, what: str) -> Path:
    """``path`` if it is a regular file (a FIFO, device or directory would block or mislead)."""
    path = Path(path)
    try:
        mode = os.stat(path).st_mode
    except OSError as exc:
        raise SfbenchError(f"{what} {path}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(mode):
        kind = "a directory" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode) else "a device or socket"
        raise SfbenchError(f"{what} {path} is {kind}, not a regular file")
    return path


def read_text(path: str | Path, what: str, limit: int = MAX_TEXT_BYTES) -> str:
    """The text of a regular file of at most ``limit`` bytes, UTF-8."""
    path = regular_file(path, what)
    if path.stat().st_size > limit:
        raise SfbenchError(f"{what} {path} is larger than {limit // 2**20} MB; not a sfbench text file")
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise SfbenchError(f"{what} {path}: cannot read it ({exc})") from None


def seed(value: int, what: str = "--seed") -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 2**32:
        raise SfbenchError(f"{what} must be in [0, 2**32), got {value!r}")
    return value


def image_size(value: int | None, what: str = "--image-size") -> int | None:
    lo, hi = IMAGE_SIZE
    if value is not None and (isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi):
        raise SfbenchError(f"{what} must be an integer in [{lo}, {hi}] pixels, got {value!r}")
    return value


def positive_int(value: int | None, what: str) -> int | None:
    if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
        raise SfbenchError(f"{what} must be a positive integer, got {value!r}")
    return value


def distance(value: float | None, what: str, hi: float = 0.5) -> float | None:
    """A non-negative finite length in metres, at most ``hi``."""
    if value is not None and (not isinstance(value, (int, float)) or not math.isfinite(value) or not 0 <= value <= hi):
        raise SfbenchError(f"{what} must be a finite number of metres in [0, {hi}], got {value!r}")
    return value


def port(value: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 65535:
        raise SfbenchError(f"--port must be in [0, 65535], got {value!r}")
    return value


IMAGE_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg")


def output_file(path: str | Path | None, what: str, suffixes: tuple[str, ...] | None = None) -> Path | None:
    """A path a command will write a file to: not a directory, under a directory (or a missing
    one), with one of ``suffixes`` when given. Checked before any work is done."""
    if path is None:
        return None
    path = Path(path)
    if path.is_dir():
        raise SfbenchError(f"{what} {path} is a directory; name a file")
    if suffixes and path.suffix.lower() not in suffixes:
        raise SfbenchError(f"{what} {path}: the file must end in {', '.join(suffixes)}")
    parent = next((p for p in [path.parent, *path.parent.parents] if p.exists()), None)
    if parent is not None and not parent.is_dir():
        raise SfbenchError(f"{what} {path}: {parent} is a file, not a directory")
    return path


def output_dir(path: str | Path | None, what: str) -> Path | None:
    """A directory a command will write into (made if missing): not an existing file."""
    if path is None:
        return None
    path = Path(path)
    existing = next((p for p in [path, *path.parents] if p.exists()), None)
    if existing is not None and not existing.is_dir():
        raise SfbenchError(f"{what} {path}: {existing} is a file, not a directory")
    return path
