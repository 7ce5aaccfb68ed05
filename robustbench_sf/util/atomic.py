"""Atomic file replacement that only ever replaces a regular file, through a temp file of its own.

``replace_target(path)`` refuses (one line) a path that exists and is not a regular file (a device
node such as /dev/null, a FIFO, a directory); ``temp_beside(path)`` makes a temp file with
``mkstemp`` in the same directory, so a foreign ``.name.tmp`` is never truncated or adopted.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

from robustbench_sf.errors import SfbenchError


def replace_target(path: Path) -> Path:
    path = Path(path)
    if path.exists() and not path.is_file() or path.is_symlink() and not path.is_file():
        raise SfbenchError(f"{path} exists and is not a regular file; refusing to replace it")
    if path.parent.exists() and not path.parent.is_dir():
        raise SfbenchError(f"{path.parent} is not a directory")
    return path


def temp_beside(path: Path) -> Path:
    """A new, empty temp file in ``path``'s directory (0644 less the umask), created here."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o644 & ~umask)
    return Path(tmp)
