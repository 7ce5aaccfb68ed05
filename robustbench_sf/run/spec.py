"""What a run is (``RunSpec``) and one episode of it (``Job``): plain data, shared by the runner,
the worker blocks and the Ray backend."""
from __future__ import annotations

from dataclasses import dataclass, field

from robustbench_sf.store.results import EpisodeKey, ResultsStore


@dataclass(frozen=True)
class RunSpec:
    task: str
    conditions: tuple[str, ...]
    policies: tuple[str, ...]
    seeds: tuple[int, ...] = (42, 43, 44)
    episodes: int = 50
    profile: str = "quick"
    checkpoints: dict = field(default_factory=dict)
    """policy name -> checkpoint path (default: the profile's checkpoint for the task)."""
    results: str = "results/runs"
    record: int = 0
    """Rollout videos per (policy, condition): the first ``record`` episodes of the first seed."""
    conditions_file: str | None = None
    fail_fast: bool = False
    allow_partial: bool = False
    """Evaluate half-trained checkpoints (refused by default)."""
    episode_timeout: float | None = None
    """Wall-clock limit (s) per episode, enforced from outside the worker; None = the task's
    default (``default_episode_timeout``), 0 = no limit."""
    worker_memory_mb: float | None = None
    """Resident-memory ceiling per worker (MB); None = 80 % of RAM shared by the workers, 0 = none."""
    recycle_after: int | None = 100
    """Replace each worker after this many episodes (None: never)."""
    retry_faults: bool = False
    """Re-run episodes whose record is a fault (by default a recorded fault counts as done)."""
    video_format: str = "mp4"
    """``mp4`` or ``gif``: the format of the ``record`` videos (``<results>/../videos/``)."""
    device: str = "cpu"
    """Where trained policies run: ``cpu`` or ``cuda`` (each worker loads its copy there)."""
    batch: int = 1
    """Episodes a worker steps in lockstep, with one batched policy call per round (policies that
    ``batches``). Episode i of a (policy, condition, seed) belongs to block i // batch, always run
    whole, so records are the same for any worker count and after a resume; each record notes
    its ``batch``. Batched arithmetic may differ from batch 1 in float rounding (~1e-6)."""
    action_steps: dict = field(default_factory=dict)
    """policy name -> actions executed from each predicted chunk before it re-plans, in place of
    the policy's own ``n_action_steps`` (an evaluation setting, not the checkpoint's): its records'
    checkpoint id ends in ``:action_steps_N``, so they are never pooled or paired with the
    policy's own setting."""

    @property
    def store(self) -> ResultsStore:
        """The results store at ``results``, the one place the run path makes it from the path
        (runner, blocks, Ray, the summary, adaptive markers and videos all take it from here). A
        property, not a cached field: ``RunSpec(**spec.__dict__)`` and pickling see only the fields."""
        return ResultsStore(self.results)


@dataclass(frozen=True)
class Job:
    policy: str
    """The name records are keyed by: the registry name, or a ``--policy pkg.mod:Class``'s ``name``."""
    checkpoint_path: str | None
    checkpoint_id: str
    condition: str
    definition: str
    seed: int
    episode: int
    source: str = ""
    """What to resolve the policy from (the name the user typed; default: ``policy``)."""
    batch: int = 1
    """Block size: ``spec.batch`` for a policy that batches, else 1 (episodes one at a time)."""
    action_steps: int | None = None
    """``spec.action_steps`` for this policy (None: its own ``n_action_steps``)."""

    def key(self, task: str) -> EpisodeKey:
        return EpisodeKey(task, self.condition, self.definition, self.policy, self.checkpoint_id, self.seed,
                          self.episode)


MAX_JOBS = 1_000_000
"""Episodes one run may plan (a typo like --episodes 100000000 fails in one line, not after a
minute of building jobs)."""
