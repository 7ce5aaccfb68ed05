"""Schedules episode keys over workers, skipping the ones already in the results store.

Every episode runs through ``robustbench_sf.rollout.episode`` (``run_episode``, or ``run_episodes`` for a
block of ``--batch`` episodes stepped in lockstep). Workers are supervised processes
started with ``spawn`` (MuJoCo and fork do not mix; ``robustbench_sf.run.workers``); each builds its own
env and loads each checkpoint once; a worker that crashes, hangs or leaks costs one episode, which
is recorded as a fault. Records are a function of the key and the batch size only (blocks are fixed
by episode index), so they are identical whatever the worker count or order (wall-clock and
inference times aside).
"""
from __future__ import annotations

import math

from robustbench_sf.api import kind_of
from robustbench_sf.errors import SfbenchError
from robustbench_sf.run.block import WORKER_PRELOAD, run_block, warm_worker
from robustbench_sf.run.spec import MAX_JOBS, Job, RunSpec
from robustbench_sf.run.tally import account as _account
from robustbench_sf.run.tally import worker_fault_record
from robustbench_sf.run.workers import Fault, SupervisedPool
from robustbench_sf.store.claims import ClaimGate
from robustbench_sf.util.progress import CountBar
from robustbench_sf.util.provenance import check_rendering

STALE_WITHOUT_TIMEOUT_S = 6 * 3600.0
"""With no episode timeout (``--episode-timeout 0``), another host's claim is taken over after this
long (a crashed machine's claims must not block a store for ever; no episode runs for 6 h)."""


def _header_config(path: str) -> dict | None:
    """The policy config a checkpoint file's header holds (None: not an sfbench checkpoint)."""
    try:
        from robustbench_sf.train.checkpoint import read_meta

        config = read_meta(path).get("config")
    except Exception:  # noqa: BLE001  (a foreign adapter's file: no config to note)
        return None
    return config if isinstance(config, dict) else None


def plan(spec: RunSpec) -> list[Job]:
    """Every job of the run, validated up front (unknown names, missing checkpoints: one error)."""
    from robustbench_sf.protocol.conditions import definition_id, get_condition
    from robustbench_sf.registry import POLICIES, TASKS
    from robustbench_sf.train.checkpoint import file_hash
    from robustbench_sf.train.training import checkpoint_path

    TASKS.get(spec.task)
    if spec.episodes <= 0:
        raise SfbenchError(f"--episodes must be positive, got {spec.episodes}")
    if spec.episodes * len(spec.seeds) * len(spec.conditions) * len(spec.policies) > MAX_JOBS:
        raise SfbenchError(f"{spec.episodes} episodes x {len(spec.seeds)} seeds x {len(spec.conditions)} conditions "
                           f"x {len(spec.policies)} policies is more than {MAX_JOBS:,} episodes in one run")
    for option, value in (("--episode-timeout", spec.episode_timeout), ("--worker-memory", spec.worker_memory_mb)):
        if value is not None and (not math.isfinite(value) or value < 0):
            raise SfbenchError(f"{option} must be a finite number >= 0 (0 = no limit), got {value}")
    if spec.batch <= 0:
        raise SfbenchError(f"--batch must be positive, got {spec.batch}")
    if spec.device not in ("cpu", "cuda"):
        raise SfbenchError(f"--device must be cpu or cuda, got {spec.device!r}")
    if spec.device == "cuda":
        import torch
        if not torch.cuda.is_available():
            raise SfbenchError("--device cuda but no CUDA device is available")
    if spec.video_format not in ("mp4", "gif"):
        raise SfbenchError(f"--video-format must be mp4 or gif, got {spec.video_format!r}")
    if not spec.policies:
        raise SfbenchError(f"no trained policy found for {spec.task}; train one with: "
                           f"sfbench train --task {spec.task} --policy a2a --profile {spec.profile}")
    defs = {c: definition_id(get_condition(c, spec.conditions_file), spec.task) for c in spec.conditions}
    jobs = []
    for name in spec.policies:
        cls = POLICIES.get(name, allow_import=True)
        if kind_of(cls).privileged and not callable(getattr(cls, "bind", None)):
            raise SfbenchError(f"policy '{name}' is privileged but has no bind(env) method to receive the env")
        batch = spec.batch if class_batches(cls) else 1
        if kind_of(cls).remote:  # a policy server: it says who it is
            path, record_name, ckpt = _remote_identity(cls, spec.checkpoints.get(name))
        else:
            record_name = record_name_of(name, cls)
            path = checkpoint_path(name, spec.task, spec.profile, spec.checkpoints.get(name), spec.allow_partial)
            ckpt = file_hash(path) if path else "none"
        steps = spec.action_steps.get(name)
        if steps is not None:
            _check_action_steps(name, cls, path, steps)
            ckpt = f"{ckpt}:action_steps_{steps}"
        for cond in spec.conditions:
            for seed in spec.seeds:
                jobs += [Job(record_name, str(path) if path else None, ckpt, cond, defs[cond], seed, i, name, batch,
                             steps) for i in range(spec.episodes)]
    unknown = sorted(set(spec.action_steps) - set(spec.policies))
    if unknown:
        raise SfbenchError(f"--action-steps names {', '.join(unknown)}, which this run does not evaluate "
                           f"(its policies: {', '.join(spec.policies)})")
    return jobs


def _check_action_steps(name: str, cls, path, steps) -> None:
    """An ``--action-steps`` value: a whole number from 1 to the policy's chunk length T_p (its
    checkpoint's config for a trained policy), else one line."""
    horizon = int(getattr(cls, "horizon", 1))
    if path is not None and kind_of(cls).trainable:
        from robustbench_sf.train.checkpoint import check_header
        horizon = int(getattr(check_header(path, expect=cls.name)[1], "horizon", horizon))
    if isinstance(steps, bool) or not isinstance(steps, int) or not 1 <= steps <= horizon:
        raise SfbenchError(f"--action-steps {name}={steps}: {name} predicts chunks of {horizon} actions, so it "
                           f"executes 1 to {horizon} of each")


REMOTE_PREFIX = "remote-"
"""Records of a served policy go under ``remote-<the name it declares>``: a server never takes a
registered policy's name (one calling itself ``expert`` must not pass for the privileged expert)."""


def _remote_identity(cls, address: str | None) -> tuple[str, str, str]:
    """(address, record name, checkpoint id) of a policy server, from its validated handshake."""
    if not address:
        raise SfbenchError("--policy remote needs --address HOST:PORT of a policy server (sfbench serve)")
    try:
        meta = cls.handshake(address)
    except (OSError, ValueError, RuntimeError) as exc:
        raise SfbenchError(str(exc)) from None
    if not isinstance(meta.get("checkpoint"), str) or not meta["checkpoint"]:
        raise SfbenchError(f"the policy server at {address} declares no checkpoint id")
    return address, REMOTE_PREFIX + meta["name"], meta["checkpoint"]


def class_batches(cls) -> bool:
    """Whether a policy class may batch (``batches`` true, or a property its instances decide)."""
    import inspect
    attr = inspect.getattr_static(cls, "batches", False)
    return True if isinstance(attr, property) else bool(attr)


def record_name_of(name: str, cls) -> str:
    """Records of a registered policy go under its registry name; those of a ``pkg.mod:Class`` the
    user typed go under the class's own ``name`` (so moving the module keeps its rows), which must
    be set and must not be another registered policy's name."""
    from robustbench_sf.registry import POLICIES

    if ":" not in name:
        return name
    own = getattr(cls, "name", "")
    if not own or own == "policy" or ":" in own:
        raise SfbenchError(f"policy class '{name}' needs its own `name` class attribute (records are keyed by it)")
    if own in POLICIES.names() and POLICIES.get(own) is not cls:
        raise SfbenchError(f"policy class '{name}' calls itself '{own}', the name of a registered policy; "
                           f"give it its own name")
    return own


def blocks(spec: RunSpec, jobs: list[Job], todo: set[int]) -> list[tuple[list[Job], list[bool]]]:
    """Group ``jobs`` into blocks of ``job.batch`` consecutive episodes of one (policy, checkpoint,
    condition, seed): episode i is in block i // batch whatever the worker count or what is already
    stored (a policy that does not batch has blocks of one). Returns the blocks holding any job
    index in ``todo``, each whole, with which of its episodes to write."""
    groups: dict = {}
    for i, j in enumerate(jobs):
        groups.setdefault((j.policy, j.checkpoint_id, j.condition, j.seed, j.episode // j.batch), []).append(i)
    return [([jobs[i] for i in idx], [i in todo for i in idx])
            for idx in groups.values() if any(i in todo for i in idx)]


def default_episode_timeout(task: str) -> float:
    """Seconds an episode of ``task`` may take before it is a fault: 60 s of setup (imports,
    checkpoint, env) + 2 s per control step of the horizon (the slowest quick-profile policy needs
    ~0.02 s per step on one core, so this only catches hangs)."""
    from robustbench_sf.registry import TASKS

    return 60.0 + 2.0 * TASKS.get(task).config_cls().horizon


def default_worker_memory_mb(workers: int) -> float:
    """80 % of this machine's RAM shared by ``workers`` workers (MB)."""
    import psutil

    return 0.8 * psutil.virtual_memory().total / 2**20 / max(workers, 1)


def run(spec: RunSpec, workers: int = 1, progress: bool = True, backend: str = "local",
        address: str | None = None, isolate: bool = True, jobs: list[Job] | None = None) -> dict:
    """Run every missing episode of ``spec``; returns {planned, skipped, ran, failures,
    faults_recorded, corrupt, claimed_elsewhere, done_elsewhere (counts), success ((policy,
    condition) -> rate of this run's episodes), faults ("policy/condition: reason" -> count)}.

    backend "local": ``workers`` supervised processes on this machine (``robustbench_sf.run.workers``):
    a worker that crashes, hangs past ``spec.episode_timeout`` or outgrows ``spec.worker_memory_mb``
    is replaced and its episode recorded as a fault. ``isolate=False`` (Python API only) runs a
    single worker's episodes in this process instead: faster to start, no containment.
    backend "ray": episodes are Ray tasks on the cluster at ``address`` (or a local Ray instance
    with ``workers`` CPUs); records come back to this process, which writes them, so resume and
    atomicity are the same. Existing corrupt records are moved to ``<results>/.corrupt`` and re-run.
    ``jobs``: ``plan(spec)`` when the caller has made it already (the run plans once)."""
    if workers <= 0:
        raise SfbenchError(f"--workers must be positive, got {workers}")
    if backend not in ("local", "ray"):
        raise SfbenchError(f"unknown --backend '{backend}'; valid: local, ray")
    store = spec.store
    jobs = plan(spec) if jobs is None else jobs
    store.check_writable()
    for policy, ckpt in sorted({(j.policy, j.checkpoint_id) for j in jobs}):
        store.name_current(spec.task, policy, ckpt)  # this run's checkpoint is the table's, explicitly
    for path, ckpt in sorted({(j.checkpoint_path, j.checkpoint_id) for j in jobs if j.checkpoint_path}):
        config = _header_config(path)
        if config is not None:
            store.note_config(ckpt, config)
    todo, recorded_faults, corrupt = set(), 0, 0
    for i, job in enumerate(jobs):
        status = store.status(job.key(spec.task))
        if status == "corrupt":
            store.quarantine(job.key(spec.task))
            corrupt += 1
        if _to_run(status, spec):
            todo.add(i)
        elif status == "fault":
            recorded_faults += 1
    work = blocks(spec, jobs, todo)
    if work and backend == "local":
        check_rendering()  # the episodes render on this machine (on Ray, the cluster's workers do)
    timeout = default_episode_timeout(spec.task) if spec.episode_timeout is None else spec.episode_timeout
    gate = ClaimGate(store, spec.task, work, lambda status: _to_run(status, spec),
                     stale_s=2 * timeout + 300 if timeout else STALE_WITHOUT_TIMEOUT_S)
    tally: dict = {}
    bar = CountBar("episodes", len(todo), progress)
    failures = 0
    try:
        if backend == "ray" and work:
            from robustbench_sf.run.ray_backend import run_ray
            admitted = [(b, w) for b, w in (gate.admit(i) for i in range(len(work))) if b is not None]
            failures += run_ray(spec, admitted, workers, address, store, tally, bar, timeout)
        elif workers == 1 and not isolate:
            for i in range(len(work)):
                block, write = gate.admit(i)
                if block is not None:
                    for out in run_block(spec, block, write):
                        failures += _account(spec, out, tally, bar)
                    gate.finished(i)
        elif work:
            memory = default_worker_memory_mb(workers) if spec.worker_memory_mb is None else spec.worker_memory_mb
            alone = _supervised(spec, work, gate, workers, timeout, memory, store, tally, bar, split=True)
            failures += alone.pop()
            if alone:  # blocks whose worker died or hung: each episode again on its own (same records)
                retry = ClaimGate(store, spec.task, alone, lambda status: _to_run(status, spec), gate.claims.stale_s)
                try:
                    failures += _supervised(spec, alone, retry, workers, timeout, memory, store, tally, bar,
                                            split=False)[-1]
                finally:
                    retry.claims.release_all()
    finally:
        gate.claims.release_all()
        bar.close()
    faults = tally.pop("_faults", {})
    ran = sum(n for _, n in tally.values())
    return {"planned": len(jobs), "skipped": len(jobs) - len(todo), "ran": ran, "failures": failures,
            "faults_recorded": recorded_faults, "corrupt": corrupt,
            "claimed_elsewhere": gate.claimed_elsewhere, "done_elsewhere": gate.done_elsewhere,
            "success": {k: v[0] / v[1] for k, v in tally.items()},
            "faults": {f"{p}/{c}: {reason}": n for ((p, c), reason), n in faults.items()}}


def _supervised(spec: RunSpec, work: list, gate, workers: int, timeout: float, memory: float, store, tally: dict,
                bar, split: bool) -> list:
    """Run ``work`` on supervised workers. Each episode of a block may take ``timeout`` s from the
    block's start (all of a block's episodes start together and run in lockstep), whatever the
    batch; workers are recycled after ``spec.recycle_after`` episodes. A block whose worker crashed,
    hung or outgrew its memory: with ``split`` and more than one episode to write, its episodes come
    back as blocks of one, to be run alone (a record is a function of its key, so an episode alone
    gives the record it would have had in the block), and only the episode that faults alone is
    recorded as a fault; otherwise each of its episodes is recorded as that fault. Returns the
    blocks to run alone, then the failure count."""
    recycle = -(-spec.recycle_after // max(len(b) for b, _ in work)) if spec.recycle_after else None
    pool = SupervisedPool(run_block, workers, timeout_s=timeout or None, memory_mb=memory or None,
                          recycle_after=recycle, warm=warm_worker, preload=WORKER_PRELOAD)
    alone, failures = [], 0
    for index, outs in pool.imap_unordered([(spec, block, write) for block, write in work], admit=gate.admit_args):
        if isinstance(outs, Fault):
            (block, write), reason, outs = work[index], outs.reason, []
            if split and sum(write) > 1:
                alone += [([job], [True]) for job, keep in zip(block, write) if keep]
            else:
                for job, keep in zip(block, write):
                    if keep:
                        store.write(job.key(spec.task), worker_fault_record(reason))
                        outs.append({"policy": job.policy, "condition": job.condition, "success": False,
                                     "failure": reason})
        gate.finished(index)
        for out in outs:
            failures += _account(spec, out, tally, bar)
    return [*alone, failures]


def _to_run(status: str, spec: RunSpec) -> bool:
    """Whether an episode whose record has ``status`` (``ResultsStore.status``) is to be run."""
    return status in ("missing", "corrupt") or (status == "fault" and spec.retry_faults)
