"""What `sfbench run` does between parsing its options and printing: the run's spec from what the
user asked (the protocol's defaults filled in, missing checkpoints trained on request, a policy
server's address routed to its adapter), and the one-paragraph account of what ran."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from robustbench_sf.api import kind_of
from robustbench_sf.errors import SfbenchError
from robustbench_sf.run.spec import RunSpec


def trained_policies(task: str, profile: str) -> list[str]:
    """Policies with a checkpoint for ``task`` under the profile's default paths."""
    from robustbench_sf.train.training import default_checkpoint, trainable_policies

    return [p for p in trainable_policies() if default_checkpoint(task, p, profile).exists()]


@dataclass
class RunRequest:
    """A run as the user asked for it (names as typed; empty lists mean the defaults)."""
    task: str
    levels: Sequence[int] = ()
    conditions: Sequence[str] = ()
    policies: Sequence[str] = ()
    seeds: Sequence[int] = (42, 43, 44)
    episodes: int = 50
    profile: str = "quick"
    checkpoint: Path | None = None
    backend: str = "local"
    address: str | None = None
    train_missing: bool = False
    options: dict = field(default_factory=dict)
    """The remaining ``RunSpec`` fields (results, record, timeouts, batch, ...)."""


def prepare(req: RunRequest) -> tuple[RunSpec, str | None]:
    """The RunSpec of ``req`` and the Ray address left for the backend (None when a policy server
    took ``--address``). Raises SfbenchError (one line) for input that cannot run."""
    from robustbench_sf.protocol.definition import current
    from robustbench_sf.protocol.profiles import get_profile
    from robustbench_sf.registry import POLICIES

    get_profile(req.profile)
    proto = current()
    conds = list(dict.fromkeys([proto.level(n) for n in req.levels] + list(req.conditions))) \
        or [proto.default_condition]
    policies = list(dict.fromkeys(req.policies)) or trained_policies(req.task, req.profile)
    if req.checkpoint and len(policies) != 1:
        raise SfbenchError("--checkpoint needs exactly one --policy")
    if req.checkpoint is not None and req.checkpoint.is_dir():
        raise SfbenchError(f"--checkpoint {req.checkpoint} is a directory, not a checkpoint file")
    if req.checkpoint is not None and req.checkpoint.exists():
        from robustbench_sf.util.inputs import regular_file
        regular_file(req.checkpoint, "--checkpoint")
    if req.train_missing:
        from robustbench_sf.train.training import checkpoint_path, train_policy

        for name in policies:
            try:
                checkpoint_path(name, req.task, req.profile, req.checkpoint)
            except SfbenchError:
                train_policy(name, req.task, req.profile)
    checkpoints = {policies[0]: str(req.checkpoint)} if req.checkpoint else {}
    address = req.address
    for name in [p for p in policies if kind_of(POLICIES.get(p, allow_import=True)).remote]:
        if req.backend == "ray":
            raise SfbenchError(f"--policy {name} runs with the local backend (its --address is the policy server's)")
        checkpoints[name] = address or ""
        address = None
    spec = RunSpec(req.task, tuple(conds), tuple(policies), tuple(req.seeds), req.episodes, req.profile,
                   checkpoints, **req.options)
    return spec, address


def account(out: dict, results) -> list[tuple[str, str]]:
    """What a finished run did, as (stream, line) pairs: "out" lines (the summary, each cell's rate)
    and "fault" lines (each kind of recorded fault)."""
    line = (f"{out['ran']} episodes run, {out['skipped']} already in {results}, {out['failures']} faults"
            + (f" ({out['faults_recorded']} more recorded before; --retry-faults re-runs them)"
               if out["faults_recorded"] else "")
            + (f"; {out['corrupt']} corrupt records moved to {results}/.corrupt and re-run" if out["corrupt"] else "")
            + (f"; {out['claimed_elsewhere']} being run by another sfbench run on this store"
               " (rerun later to check they landed)" if out["claimed_elsewhere"] else "")
            + (f"; {out['done_elsewhere']} finished by another run meanwhile" if out["done_elsewhere"] else ""))
    lines = [("out", line)]
    lines += [("out", f"  {pol:12s} {cond:14s} success {100 * rate:.0f}% (this run)")
              for (pol, cond), rate in sorted(out["success"].items())]
    lines += [("fault", f"x{n} {what}") for what, n in out["faults"].items()]
    return lines
