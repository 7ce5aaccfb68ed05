"""The Ray backend of ``runner.run``: each block of episodes is a Ray task; records come back to
the driver, which writes them; checkpoints travel through the object store by content hash."""
from __future__ import annotations

from pathlib import Path

from robustbench_sf.errors import SfbenchError
from robustbench_sf.run.block import run_block
from robustbench_sf.run.spec import Job, RunSpec
from robustbench_sf.run.tally import account as _account
from robustbench_sf.store.results import ResultsStore

RAY_STARTUP_S = 300.0
"""The driver's backstop on top of --episode-timeout: a task still running this much later is
cancelled (its worker killed), for a hang that the worker's own alarm cannot interrupt (inside a C
call). The limit itself is enforced in the worker (``ray_block``), counted after its warm-up
imports as on the local backend; a queued or starting Ray worker never eats into it."""


class BlockTimeout(Exception):
    """What a Ray task raises when its block passed --episode-timeout (the driver records it)."""


class _Alarm(BaseException):
    """The worker's alarm: a BaseException, so no ``except Exception`` in the episode loop or a
    plugin loader takes it for an ordinary error; ``ray_block`` turns it into ``BlockTimeout``."""


CLIENT_CONNECT_TRIES = 3
"""How often a ``ray://`` (Ray Client) connection is tried: Ray's client proxier intermittently
loses the per-client server it forks (ray-project/ray#63202, open in Ray 2.61: "Initialization
failure from server ... ZombieProcess"); a fresh connection gets a fresh server."""


def connect(ray, address: str | None, workers: int, tries: int = CLIENT_CONNECT_TRIES, wait_s: float = 2.0) -> None:
    """``ray.init`` for the run. No address: a fresh local instance with ``workers`` CPUs, even when
    a `ray start` cluster runs on this machine (address=None would attach to it and refuse
    num_cpus). A ``ray://`` address is retried ``tries`` times on a refused initialisation."""
    import time

    client = bool(address) and address.startswith("ray://")
    for attempt in range(1, tries + 1 if client else 2):
        try:
            ray.init(address=address or "local", num_cpus=None if address else workers, include_dashboard=False,
                     log_to_driver=False, configure_logging=False)
            return
        except ConnectionAbortedError as err:
            if not client or attempt >= tries:
                raise SfbenchError(f"Ray Client at {address} refused the connection {attempt} times: "
                                   f"{str(err).strip().splitlines()[-1]}") from err
            time.sleep(wait_s)


def run_ray(spec: RunSpec, work: list, workers: int, address: str | None, store: ResultsStore, tally: dict,
            bar, timeout: float = 0.0) -> int:
    """Run the admitted ``work`` as Ray tasks, at most one per CPU in flight. Containment as on the
    local backend: a task past ``timeout`` s (+ ``RAY_STARTUP_S``) is cancelled (its worker killed),
    a task whose worker died is not retried by Ray; either way a block with more than one episode
    to write is run again one episode per task, and what faults alone is recorded as that fault."""
    try:
        import ray
    except ImportError:
        raise SfbenchError("--backend ray needs Ray: pip install 'sfbench[ray]'") from None
    started = not ray.is_initialized()
    if started:
        connect(ray, address, workers)
    remote = ray.remote(num_cpus=1, max_retries=0)(ray_block)
    from robustbench_sf.store.record import content_hash

    shipped = {}  # checkpoint path -> (its content hash, the bytes in Ray's object store)
    for block, _ in work:
        path, ckpt = block[0].checkpoint_path, block[0].checkpoint_id
        if path and ckpt != "none" and Path(path).is_file() and path not in shipped:
            shipped[path] = (content_hash(ckpt), ray.put(Path(path).read_bytes()))
    capacity = max(1, int(ray.cluster_resources().get("CPU", workers)))
    try:
        failures, alone = _ray_pass(ray, remote, spec, work, shipped, capacity, store, tally, bar, timeout, True)
        if alone:
            failures += _ray_pass(ray, remote, spec, alone, shipped, capacity, store, tally, bar, timeout, False)[0]
    finally:
        if started:
            ray.shutdown()
    return failures


def _ray_pass(ray, remote, spec, work, shipped, capacity, store, tally, bar, timeout, split) -> tuple[int, list]:
    import time
    from collections import deque

    from robustbench_sf.run.tally import worker_fault_record

    failures, alone, queue, inflight = 0, [], deque(range(len(work))), {}

    def fault(index: int, reason: str) -> int:
        block, write = work[index]
        if split and sum(write) > 1:
            alone.extend(([job], [True]) for job, keep in zip(block, write) if keep)
            return 0
        n = 0
        for job, keep in zip(block, write):
            if keep:
                store.write(job.key(spec.task), worker_fault_record(reason))
                n += _account(spec, {"policy": job.policy, "condition": job.condition, "success": False,
                                     "failure": reason}, tally, bar)
        return n

    while queue or inflight:
        while queue and len(inflight) < capacity:
            i = queue.popleft()
            block, write = work[i]
            ref = remote.remote(spec, block, write, shipped.get(block[0].checkpoint_path), timeout)
            inflight[ref] = (i, time.monotonic())
        done, _ = ray.wait(list(inflight), num_returns=1, timeout=1.0)
        for ref in done:
            i, _ = inflight.pop(ref)
            try:
                outs = ray.get(ref)
            except ray.exceptions.RayTaskError as exc:
                cause = getattr(exc, "cause", None)
                if isinstance(cause, SfbenchError):
                    raise SfbenchError(str(cause)) from None
                if isinstance(cause, BlockTimeout):
                    failures += fault(i, f"timed out after {timeout:.0f} s (--episode-timeout)")
                    continue
                failures += fault(i, f"worker raised {type(cause).__name__ if cause else 'an error'}: {cause}")
                continue
            except ray.exceptions.RayError as exc:  # the worker process died (abort, segfault, OOM kill)
                failures += fault(i, f"worker died ({type(exc).__name__})")
                continue
            for out in outs:
                store.write(out.pop("key"), out.pop("record"))
                if "video" in out:  # recorded on a worker, written here beside the driver's store
                    rel, data = out.pop("video")
                    dest = spec.store.videos / rel
                    dest.parent.mkdir(parents=True, exist_ok=True)
                    dest.write_bytes(data)
                failures += _account(spec, out, tally, bar)
        if timeout:
            now = time.monotonic()
            for ref, (i, t0) in list(inflight.items()):
                if now - t0 > timeout + RAY_STARTUP_S:
                    ray.cancel(ref, force=True)
                    inflight.pop(ref)
                    failures += fault(i, f"timed out after {timeout:.0f} s (--episode-timeout)")
    return failures, alone


def ray_block(spec: RunSpec, block: list[Job], write: list[bool], shipped, timeout: float = 0.0) -> list[dict]:
    """A Ray task: the block's checkpoint comes through the object store (``shipped``: its hash and
    bytes), is written to this node's cache under its hash and checked against it, so workers
    need no shared files and never evaluate other weights than the driver planned. After the warm-up
    imports, a ``timeout`` s alarm interrupts a block that runs past it (``BlockTimeout``)."""
    import dataclasses
    import signal
    import tempfile

    from robustbench_sf.run.block import warm_worker

    if shipped is not None:
        import ray
        ckpt, ref = shipped
        data = ray.get(ref)
        local = materialise_checkpoint(data, ckpt, Path(tempfile.gettempdir()) / "sfbench-checkpoints")
        block = [dataclasses.replace(j, checkpoint_path=str(local)) for j in block]
    warm_worker()
    from robustbench_sf.registry import TASKS
    TASKS.get(spec.task)  # the plugin's import is warm-up too

    def alarm(signum, frame):
        raise _Alarm()

    old = signal.signal(signal.SIGALRM, alarm) if timeout else None
    if timeout:
        signal.setitimer(signal.ITIMER_REAL, timeout)
    try:
        return run_block(spec, block, write, store_here=False)
    except _Alarm:
        raise BlockTimeout(f"block passed {timeout:.0f} s") from None
    finally:
        if timeout:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, old)


def materialise_checkpoint(data: bytes, expected: str, cache: Path) -> Path:
    """Write checkpoint ``data`` to ``cache/<hash>.safetensors`` (once) and check its content hash is
    ``expected`` (the id the driver keys the records by); a mismatch is an error, never a record."""

    from robustbench_sf.train.checkpoint import bytes_hash

    got = bytes_hash(data)
    if got != expected:
        raise SfbenchError(f"shipped checkpoint has hash {got}, the run planned {expected}")
    cache.mkdir(parents=True, exist_ok=True)
    path = cache / f"{expected}.safetensors"
    if not path.exists():
        from robustbench_sf.util.atomic import atomic_write_bytes
        atomic_write_bytes(path, data)
    return path
