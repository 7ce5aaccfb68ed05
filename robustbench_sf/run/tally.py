"""What the runner and the Ray backend do with each record that comes back: the fault record of
a lost worker, and the per-cell tally behind the progress bar."""
from __future__ import annotations

from robustbench_sf.errors import SfbenchError
from robustbench_sf.run.spec import RunSpec


def worker_fault_record(reason: str) -> dict:
    """The record of an episode whose worker crashed, hung or outgrew its memory ceiling."""
    from robustbench_sf.rollout.episode import fault_record
    from robustbench_sf.store.record import with_run_fields
    from robustbench_sf.util.versions import software_versions

    return with_run_fields(fault_record(reason), versions=software_versions())


def account(spec: RunSpec, out: dict, tally: dict, bar) -> int:
    k = (out["policy"], out["condition"])
    if out["failure"]:
        faults = tally.setdefault("_faults", {})
        faults[(k, out["failure"])] = faults.get((k, out["failure"]), 0) + 1
    ok, n = tally.get(k, (0, 0))
    tally[k] = (ok + bool(out["success"]), n + 1)
    counts = {key: v for key, v in tally.items() if key != "_faults"}
    bar.advance(" ".join(f"{p}/{c} {s}/{m}" for (p, c), (s, m) in sorted(counts.items()))[-150:])
    if out["failure"] and spec.fail_fast:
        raise SfbenchError(f"--fail-fast: {out['policy']} on {out['condition']} failed: {out['failure']}")
    return int(bool(out["failure"]))
