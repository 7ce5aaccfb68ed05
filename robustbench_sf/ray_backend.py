"""The Ray backend of ``runner.run``: each block of episodes is a Ray task; records come back to
the driver, which writes them; checkpoints travel through the object store by content hash."""
from __future__ import annotations

from pathlib import Path

from robustbench_sf.errors import SfbenchError
from robustbench_sf.block import run_block
from robustbench_sf.runner import Job, RunSpec, _account
from robustbench_sf.store import ResultsStore


def run_ray(spec: RunSpec, work: list, workers: int, address: str | None, store: ResultsStore, tally: dict,
             bar) -> int:
    try:
        import ray
    except ImportError:
        raise SfbenchError("--backend ray needs Ray: pip install 'sfbench[ray]'") from None
    started = not ray.is_initialized()
    if started:
        # no --address: a fresh local instance with --workers CPUs, even when a `ray start` cluster
        # runs on this machine (address=None would attach to it and refuse num_cpus)
        ray.init(address=address or "local", num_cpus=None if address else workers, include_dashboard=False,
                 log_to_driver=False, configure_logging=False)
    remote = ray.remote(num_cpus=1)(ray_block)
    shipped = {}  # checkpoint path -> (its content hash, the bytes in Ray's object store)
    for block, _ in work:
        path, ckpt = block[0].checkpoint_path, block[0].checkpoint_id
        if path and ckpt != "none" and Path(path).is_file() and path not in shipped:
            shipped[path] = (ckpt, ray.put(Path(path).read_bytes()))
    failures = 0
    try:
        pending = [remote.remote(spec, block, write, shipped.get(block[0].checkpoint_path)) for block, write in work]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for out in ray.get(done[0]):
                store.write(out.pop("key"), out.pop("record"))
                if "video" in out:  # recorded on a worker, written here beside the driver's store
                    rel, data = out.pop("video")
                    dest = Path(spec.results).parent / rel
                    dest.parent.mkdir(parents=True, exist_ok=True)
                    dest.write_bytes(data)
                failures += _account(spec, out, tally, bar)
    finally:
        if started:
            ray.shutdown()
    return failures


def ray_block(spec: RunSpec, block: list[Job], write: list[bool], shipped) -> list[dict]:
    """A Ray task: the block's checkpoint comes through the object store (``shipped``: its hash and
    bytes), is written to this node's cache under its hash and checked against it, so workers
    need no shared files and never evaluate other weights than the driver planned."""
    import dataclasses
    import tempfile

    if shipped is not None:
        import ray
        ckpt, ref = shipped
        data = ray.get(ref)
        local = materialise_checkpoint(data, ckpt, Path(tempfile.gettempdir()) / "sfbench-checkpoints")
        block = [dataclasses.replace(j, checkpoint_path=str(local)) for j in block]
    return run_block(spec, block, write, store_here=False)


def materialise_checkpoint(data: bytes, expected: str, cache: Path) -> Path:
    """Write checkpoint ``data`` to ``cache/<hash>.safetensors`` (once) and check its content hash is
    ``expected`` (the id the driver keys the records by); a mismatch is an error, never a record."""
    import os

    from robustbench_sf.checkpoint import bytes_hash

    got = bytes_hash(data)
    if got != expected:
        raise SfbenchError(f"shipped checkpoint has hash {got}, the run planned {expected}")
    cache.mkdir(parents=True, exist_ok=True)
    path = cache / f"{expected}.safetensors"
    if not path.exists():
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_bytes(data)
        os.replace(tmp, path)
    return path
