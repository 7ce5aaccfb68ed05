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
    except (psutil.Error, ValueError, OverflowError):  # no such process, or not a pid at all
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
            pid = owner.get("pid", -1)
            created = owner.get("created")
            if isinstance(pid, bool) or not isinstance(pid, int) or not isinstance(owner.get("host"), str) or not (
                    created is None or isinstance(created, (int, float))):
                raise ValueError("not a claim")
        except (OSError, ValueError, AttributeError, RecursionError):  # not a claim sfbench wrote
            return age > 60
        if self.stale_s is not None and age > self.stale_s:
            return True
        if owner.get("host") == HOST:
            started = _process_started(pid)
            return started is None or (created is not None and abs(started - created) > 1)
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


class ClaimGate:
    """Admits a block of a run's ``work`` (a list of (jobs, write flags)) just before it runs:
    claims the episodes it will write so a concurrent run on the same store skips them, and drops
    the ones another run finished since this run planned (``to_run(status)`` says which statuses
    of ``ResultsStore.status`` still need running). ``work`` is updated in place with the episodes
    actually to write; ``finished(i)`` releases block i's claims."""

    def __init__(self, store, task: str, work: list, to_run, stale_s: float | None):
        self.store, self.task, self.work, self.to_run = store, task, work, to_run
        self.claims = Claims(store, stale_s)
        self.claimed_elsewhere = self.done_elsewhere = 0

    def _keys(self, block, write) -> list:
        return [job.key(self.task) for job, keep in zip(block, write) if keep]

    def admit(self, index: int):
        """(block, write) to run now, or (None, None) if there is nothing left of it to run here."""
        block, write = self.work[index]
        if not self.claims.acquire_all(self._keys(block, write)):
            self.claimed_elsewhere += sum(write)
            return None, None
        fresh = [keep and self.to_run(self.store.status(job.key(self.task))) for job, keep in zip(block, write)]
        for job, keep, now in zip(block, write, fresh):
            if keep and not now:
                self.done_elsewhere += 1
                self.claims.release(job.key(self.task))
        if not any(fresh):
            return None, None
        self.work[index] = (block, fresh)
        return block, fresh

    def admit_args(self, index: int, args: tuple):
        """``SupervisedPool`` form of ``admit``: the worker's (spec, block, write), or None to skip."""
        block, write = self.admit(index)
        return None if block is None else (args[0], block, write)

    def finished(self, index: int) -> None:
        block, write = self.work[index]
        for key in self._keys(block, write):
            self.claims.release(key)
