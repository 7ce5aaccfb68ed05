"""A run's summary as one JSON document (LeRobot's ``eval_info.json`` habit): per (policy,
condition) cell the success rate, its Wilson 95 % interval, n, faults and every episode's outcome,
plus the run's configuration and the software versions. Computed from the store's records of the
run's planned episode keys, so it covers episodes an earlier, interrupted run wrote too."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from robustbench_sf.analysis.stats import wilson
from robustbench_sf.errors import SfbenchError


def run_summary(spec, jobs) -> dict:
    """``spec``: the RunSpec; ``jobs``: its planned jobs (``runner.plan``). Missing records are
    counted under ``missing`` (a run stopped by --fail-fast)."""
    import pyarrow.parquet as pq

    store = spec.store
    cells: dict = {}
    versions = {}
    for job in jobs:
        cell = cells.setdefault((job.policy, job.condition), {
            "policy": job.policy, "condition": job.condition, "definition": job.definition,
            "checkpoint": job.checkpoint_id, "episodes": [], "missing": 0})
        path = store.path(job.key(spec.task))
        if not path.exists():
            cell["missing"] += 1
            continue
        rec = pq.read_table(path).to_pylist()[0]
        versions = json.loads(rec.get("versions") or "{}") or versions
        cell["episodes"].append({"seed": job.seed, "episode": job.episode, "success": bool(rec["success"]),
                                 "steps": int(rec["steps"]), "failure": rec.get("failure") or "",
                                 "batch": int(rec.get("batch") or 1)})
    out = []
    for cell in cells.values():
        eps = cell["episodes"]
        k, n = sum(e["success"] for e in eps), len(eps)
        lo, hi = wilson(k, n) if n else (None, None)
        out.append({**cell, "n": n, "successes": k, "success": k / n if n else None, "ci95": [lo, hi],
                    "faults": sum(bool(e["failure"]) for e in eps)})
    return {"task": spec.task, "cells": out, "config": dataclasses.asdict(spec), "versions": versions}


def write_run_summary(spec, jobs, path: str | Path) -> Path:
    from robustbench_sf.util.atomic import atomic_write_text, replace_target

    path = replace_target(Path(path))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SfbenchError(f"cannot write --json {path}: {exc.strerror or exc}") from None
    return atomic_write_text(path, json.dumps(run_summary(spec, jobs), indent=1, default=str) + "\n")
