"""Worker processes that start warm.

Workers are forked from a fork server (``multiprocessing``'s ``forkserver`` start method), a clean
process started once per parent that imports the slow modules (torch, MuJoCo, robosuite) once;
each worker is a fork of it and starts in ~0.05 s instead of the 3-5 s a ``spawn``-ed interpreter
spends importing them. The fork server creates no render context and runs no torch operation, so
nothing that does not survive a fork (EGL contexts, thread pools) exists before the fork; each
worker makes its own. A worker takes the parent's current environment (``worker_started``), as a
spawned one would: the fork server's is the one it started with.
"""
from __future__ import annotations

import multiprocessing as mp
import os
from typing import Sequence

_PRELOADED: list[str] = []


def worker_context(preload: Sequence[str] = ()) -> mp.context.BaseContext:
    """The ``multiprocessing`` context to start workers with: the fork server, importing the
    modules ``preload`` names (dotted module names) when it starts. Modules asked for after this
    process's fork server started are imported by each worker instead (correct, only slower)."""
    for name in preload:
        if name not in _PRELOADED:
            _PRELOADED.append(name)
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(list(_PRELOADED))
    return ctx


def worker_started(env: dict[str, str], parent_pid: int | None = None) -> None:
    """What a worker does first: take ``env`` (the parent's environment when it asked for this
    worker) as its own, and let go of the fork server's liveness pipe, which every worker
    inherits: while a worker holds it the fork server cannot see its parent exit, and outlives
    a ``kill -9`` of it together with its workers. With ``parent_pid`` (the process that asked
    for the worker), the worker dies with it (``die_with_parent``): a pool's workers (training
    jobs, demo recorders) never outlive a killed ``sfbench`` command."""
    if dict(os.environ) != env:
        os.environ.clear()
        os.environ.update(env)
    from multiprocessing import forkserver

    server = getattr(forkserver, "_forkserver", None)
    fd = getattr(server, "_forkserver_alive_fd", None)
    if fd is not None:
        try:
            os.close(fd)
        except OSError:
            pass
        server._forkserver_alive_fd = None
    if parent_pid is not None:
        die_with_parent(parent_pid)


def parent_alive(pid: int) -> bool:
    """Whether process ``pid`` still exists (a fork server's worker's parent is the fork server,
    so ``os.getppid()`` cannot say whether the process that asked for the worker is alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def die_with_parent(parent_pid: int) -> None:
    """Have the kernel SIGKILL this process when its parent dies (Linux ``PR_SET_PDEATHSIG``), so a
    ``kill -9`` (or a SIGTERM) of ``sfbench run``, ``train`` or ``reproduce`` never leaves a worker (an
    evaluation, a training job, a demo recorder, or the policy hanging in it) running; if the
    parent (``parent_pid``) is already gone, exit now. The kernel's parent is the fork server,
    which exits when the run does (its pipe from the run closes), and takes its workers with it."""
    import signal

    try:
        import ctypes
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: the parent's own cleanup is all there is
        pass
    if os.getppid() == 1 or not parent_alive(parent_pid):
        os._exit(1)
