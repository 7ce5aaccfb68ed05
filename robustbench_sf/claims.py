"""Episode claims: concurrent ``sfbench run``s on one results store split the work.

Before a run dispatches a block of episodes it claims every episode it will write, by creating
``.<record name>.claim`` beside the record's path with ``O_CREAT | O_EXCL`` (atomic on a local
filesystem and on NFSv3+). A claim holds ``{"pid", "host", "created", "time"}`` and is removed once
the episode's record (or fault record) is written. A claim is *stale*, and may be taken over, when
its process is gone (same host: the pid is dead or belongs to a newer process) or when it is older
than ``stale_s`` seconds (any host: a crashed machine). Taking over renames the stale file away
and creates a fresh claim with ``O_EXCL``.

Records are deterministic per key, so a claim only saves work; it never decides what is recorded
(in the rare race where two runs take over one stale claim at once, both run the episode and write
the same record).
"""
from __future__ import annotations

import json
import os
import socket
import time
from pathlib import Path

import psutil

HOST = socket.gethostname()


def _process_started(pid: int) -> float | None:
    """Creation time (s since the epoch) of process ``pid``, or None if there is none."""
    try:
        return psutil.Process(pid).create_time()
    except psutil.Error:
        return None


class Claims:
    """The claims one run holds on ``store``'s episode records."""

    def __init__(self, store, stale_s: float | None = None):
        """``store``: a ``ResultsStore``; ``stale_s``: age (s) after which any claim may be taken
        over (None: only claims of dead processes on this host are stale)."""
        self.store, self.stale_s = store, stale_s
        self.held: set[Path] = set()
        self.me = {"pid": os.getpid(), "host": HOST, "created": _process_started(os.getpid())}

    def path(self, key) -> Path:
        record = self.store.path(key)
        return record.with_name(f".{record.stem}.claim")

    def _create(self, path: Path) -> bool:
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            return False
        with os.fdopen(fd, "w") as f:
            json.dump({**self.me, "time": time.time()}, f)
        self.held.add(path)
        return True

    def is_stale(self, path: Path) -> bool:
        """Whether the claim at ``path`` belongs to no live run (unreadable claims count as stale
        once older than a minute: a writer killed between create and write)."""
        try:
            age = time.time() - path.stat().st_mtime
        except FileNotFoundError:
            return True
        try:
            owner = json.loads(path.read_text())
        except (OSError, ValueError):
            return age > 60
        if self.stale_s is not None and age > self.stale_s:
            return True
        if owner.get("host") == HOST:
            started = _process_started(int(owner.get("pid", -1)))
            return started is None or (owner.get("created") is not None and abs(started - owner["created"]) > 1)
        return False

    def acquire(self, key) -> bool:
        """Claim ``key``'s episode; False if a live run holds it."""
        path = self.path(key)
        if self._create(path):
            return True
        if not self.is_stale(path):
            return False
        aside = path.with_name(f"{path.name}.stale.{os.getpid()}")
        try:
            os.rename(path, aside)  # only one of the runs that found it stale gets here
        except FileNotFoundError:
            pass
        else:
            aside.unlink(missing_ok=True)
        return self._create(path)

    def acquire_all(self, keys) -> bool:
        """Claim every key or none (the ones taken are released if one is held elsewhere)."""
        taken = []
        for key in keys:
            if not self.acquire(key):
                for k in taken:
                    self.release(k)
                return False
            taken.append(key)
        return True

    def release(self, key) -> None:
        path = self.path(key)
        if path in self.held:
            self.held.discard(path)
            path.unlink(missing_ok=True)

    def release_all(self) -> None:
        for path in list(self.held):
            path.unlink(missing_ok=True)
        self.held.clear()
