"""Supervised worker processes: a fault inside a policy stays inside its episode.

Each worker is a process forked from a warm fork server (``util/processes.py``) that runs one job
at a time and sends the result back over its own pipe. The parent watches every busy worker and
kills and replaces one that

- dies (``os.abort()``, a segfault, the OOM killer): the job's fault names the signal or exit code;
- runs one job longer than ``timeout_s`` seconds (a hang in ``act()``);
- grows past ``memory_mb`` megabytes resident (a leak), polled every ``poll_s`` seconds.

A worker is also replaced after ``recycle_after`` jobs, so a slow leak never accumulates. The job
that was running comes back as a :class:`Fault`; the other jobs are unaffected.
"""
from __future__ import annotations

import os
import signal
import time
from collections import deque
from dataclasses import dataclass
from multiprocessing.connection import wait
from typing import Any, Callable, Iterator, Sequence

from robustbench_sf.errors import SfbenchError
from robustbench_sf.util.processes import die_with_parent, worker_context, worker_started


@dataclass(frozen=True)
class Fault:
    """A job that ended without a result; ``reason`` is one line (signal, exit code, limit)."""
    reason: str


def _serve(conn, fn: Callable, warm: Callable | None, parent_pid: int | None = None,
           env: dict[str, str] | None = None) -> None:
    """Worker loop: take the parent's environment ``env``, run ``warm()`` (slow imports not
    preloaded), send ("ready", None), then receive argument tuples and send ("ok", result) /
    ("user_error" | "error", text)."""
    if parent_pid is not None:
        die_with_parent(parent_pid)
    if env is not None:
        worker_started(env)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    if warm is not None:
        warm()
    conn.send(("ready", None))
    while True:
        try:
            args = conn.recv()
        except EOFError:
            return
        if args is None:
            return
        try:
            reply = ("ok", fn(*args))
        except SfbenchError as exc:
            reply = ("user_error", str(exc))
        except Exception as exc:  # anything else is this job's fault, not the run's
            reply = ("error", f"worker raised {type(exc).__name__}: {exc}")
        conn.send(reply)


def death_reason(exitcode: int | None) -> str:
    """'killed by SIGABRT' for a negative exit code (the signal), 'exited with code N' otherwise."""
    if exitcode is not None and exitcode < 0:
        try:
            return f"worker killed by {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"worker killed by signal {-exitcode}"
    return f"worker exited with code {exitcode}"


def resident_mb(pid: int) -> float:
    """Resident set size of process ``pid`` in MB (0 if it is gone)."""
    import psutil

    try:
        return psutil.Process(pid).memory_info().rss / 2**20
    except psutil.Error:
        return 0.0


class _Worker:
    def __init__(self, ctx, fn: Callable, warm: Callable | None):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_serve, args=(child, fn, warm, os.getpid(), dict(os.environ)), daemon=True)
        self.proc.start()
        child.close()
        self.index: int | None = None
        self.ready = False
        self.started = 0.0
        self.jobs_done = 0

    def assign(self, index: int, args: tuple) -> None:
        self.index, self.started = index, time.monotonic()
        self.conn.send(args)

    def stop(self, kill: bool = False) -> None:
        if kill:
            self.proc.kill()
        else:
            try:
                self.conn.send(None)
            except OSError:
                pass
        self.proc.join(timeout=5)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        self.conn.close()


class SupervisedPool:
    """``workers`` supervised processes running ``fn(*args)`` for each argument tuple."""

    def __init__(self, fn: Callable, workers: int, timeout_s: float | None = None, memory_mb: float | None = None,
                 recycle_after: int | None = None, poll_s: float = 0.1, warm: Callable | None = None,
                 preload: Sequence[str] = ()):
        """``preload``: modules the fork server imports once for every worker; ``warm``: run once
        in each new worker before its first job (imports); the timeout counts from when the worker
        is warm and has the job."""
        self.fn, self.n, self.warm = fn, workers, warm
        self.timeout_s, self.memory_mb, self.recycle_after, self.poll_s = timeout_s, memory_mb, recycle_after, poll_s
        self.ctx = worker_context(preload)  # forked from a server with no render context (see processes.py)
        self.replaced = 0

    def imap_unordered(self, items: Sequence[tuple],
                       admit: Callable[[int, tuple], tuple | None] | None = None) -> Iterator[tuple[int, Any]]:
        """Yield (index into ``items``, result or Fault) as jobs finish. A job that raised
        SfbenchError in its worker is re-raised here (bad input stops the run, in one line).
        ``admit(index, args)``, called just before a job is handed to a free worker, returns the
        arguments to run it with, or None to skip it (nothing is yielded for a skipped job)."""
        pending = deque(enumerate(items))
        pool = [_Worker(self.ctx, self.fn, self.warm) for _ in range(min(self.n, len(items)))]
        try:
            while pending or any(w.index is not None for w in pool):
                for w in pool:
                    while w.index is None and pending:
                        index, args = pending.popleft()
                        args = args if admit is None else admit(index, args)
                        if args is not None:
                            w.assign(index, args)
                busy = [w for w in pool if w.index is not None]
                wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], timeout=self.poll_s)
                for i, w in enumerate(pool):
                    if w.index is None:
                        continue
                    result, replace = self._check(w)
                    if result is None:
                        continue
                    index, w.index = w.index, None
                    if replace:
                        pool[i] = _Worker(self.ctx, self.fn, self.warm)
                        self.replaced += 1
                    if isinstance(result, tuple) and result[0] == "user_error":
                        raise SfbenchError(result[1])
                    yield index, result
        finally:
            for w in pool:
                w.stop(kill=w.index is not None)

    def _check(self, w: _Worker) -> tuple[Any, bool]:
        """(result or Fault or None if still running, whether the worker must be replaced)."""
        if w.conn.poll():
            try:
                kind, value = w.conn.recv()
            except (EOFError, OSError):
                w.proc.join(timeout=1)
                return Fault(death_reason(w.proc.exitcode)), True
            if kind == "ready":
                w.ready, w.started = True, time.monotonic()
                return None, False
            w.jobs_done += 1
            recycle = self.recycle_after is not None and w.jobs_done >= self.recycle_after
            if recycle:
                w.stop()
            if kind == "ok":
                return value, recycle
            if kind == "user_error":
                return ("user_error", value), recycle
            return Fault(value), recycle
        if not w.proc.is_alive():
            w.proc.join(timeout=1)
            reason = death_reason(w.proc.exitcode)
            w.stop()
            return Fault(reason), True
        if self.timeout_s and w.ready and time.monotonic() - w.started > self.timeout_s:
            w.stop(kill=True)
            return Fault(f"timed out after {self.timeout_s:.0f} s (--episode-timeout)"), True
        if self.memory_mb:
            rss = resident_mb(w.proc.pid)
            if rss > self.memory_mb:
                w.stop(kill=True)
                return Fault(f"worker grew to {rss:.0f} MB, over the {self.memory_mb:.0f} MB ceiling "
                             f"(--worker-memory)"), True
        return None, False
