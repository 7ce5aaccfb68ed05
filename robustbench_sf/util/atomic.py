"""Atomic replacement of a file (only ever a regular file) or a directory, through a temp of its own.

``replace_target(path)`` refuses (one line) a path that exists and is not a regular file (a device
node such as /dev/null, a FIFO, a directory); ``temp_beside(path)`` makes a temp file with
``mkstemp`` in the same directory, so a foreign ``.name.tmp`` is never truncated or adopted;
``atomic_dir`` does the same for a whole directory (a dataset).
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Callable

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


def atomic_write(path: Path, write: Callable[[Path], None], errors: tuple[type[BaseException], ...] = ()) -> Path:
    """Write ``path`` all at once: ``write(tmp)`` fills a temp file beside it (``temp_beside``),
    which then replaces ``path``; the parent directory is made if missing. A reader sees the old
    file or the new one, never half of one; on any failure no temp file is left, and an ``OSError``
    (or one of ``errors``) ends in one line. The one way sfbench writes a file it may overwrite."""
    path = replace_target(Path(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_beside(path)
    try:
        write(tmp)
        os.replace(tmp, path)
    except (OSError, *errors) as exc:  # disk full, permissions
        raise SfbenchError(f"could not write {path}: {getattr(exc, 'strerror', None) or exc}") from None
    finally:
        tmp.unlink(missing_ok=True)
    return path


def atomic_dir(path: Path, write: Callable[[Path], None], remove_old: Callable[[Path], None],
               what: str = "") -> Path:
    """Write the directory ``path`` all at once: ``write(tmp)`` fills a new temp directory beside it
    (``mkdtemp``, ours alone: a foreign ``.name.*.tmp`` sibling is never adopted nor deleted); then
    ``remove_old(path)`` clears an existing ``path`` and the temp directory is renamed onto it. On any
    failure the temp directory is removed; an ``OSError`` ends in one line (naming ``what`` it was)."""
    import shutil

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    try:
        write(tmp)
        if path.exists():
            remove_old(path)
        os.replace(tmp, path)
    except OSError as exc:
        raise SfbenchError(f"could not write {what + ' ' if what else ''}{path}: {exc.strerror or exc}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return path


def atomic_write_text(path: Path, text: str) -> Path:
    return atomic_write(path, lambda tmp: tmp.write_text(text))


def atomic_write_bytes(path: Path, data: bytes) -> Path:
    return atomic_write(path, lambda tmp: tmp.write_bytes(data))
