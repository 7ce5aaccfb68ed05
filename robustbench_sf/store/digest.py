"""A compacted store is tamper-evident: its manifest carries a digest of every cell's records.

Per (condition, policy) cell of a task, the digest is a SHA-256 over the cell's rows in key order
(seed, episode) of what a table or a comparison reads: seed, episode, success, steps and the
actions digest. The task's digest is the digest of its cells' digests. ``sfbench store compact``
writes them (``manifest["tasks"][task]["digests"]``); every read of a store with a manifest
(``read_current``: report, table, table --reference, compact, plan --pilot) and
``sfbench store verify`` recompute them and refuse, in one line naming the cell, a store whose
records disagree: a flipped success, a dropped cell, an edited trajectory.
"""
from __future__ import annotations

import hashlib

import pandas as pd

from robustbench_sf.errors import SfbenchError

FIELDS = ("seed", "episode", "success", "steps", "actions_digest")


def _cell_digest(rows: pd.DataFrame) -> str:
    h = hashlib.sha256()
    for seed, episode, success, steps, actions in rows.sort_values(["seed", "episode"])[list(FIELDS)].itertuples(
            index=False):
        h.update(f"{int(seed)},{int(episode)},{int(bool(success))},{int(steps)},{actions or ''};".encode())
    return h.hexdigest()[:32]


def task_digests(rows: pd.DataFrame) -> dict:
    """{"cells": {"condition/policy": {"digest", "episodes"}}, "task": digest} of one task's records."""
    cells = {f"{cond}/{pol}": {"digest": _cell_digest(g), "episodes": int(len(g))}
             for (cond, pol), g in rows.groupby(["condition", "policy"], sort=True)}
    whole = hashlib.sha256("".join(f"{k}={v['digest']};" for k, v in sorted(cells.items())).encode())
    return {"cells": cells, "task": whole.hexdigest()[:32]}


def verify(frame: pd.DataFrame, manifest: dict | None, where: str) -> int:
    """Check ``frame`` (a store's records) against ``manifest``'s digests; returns the cells checked.
    A task without digests (a manifest older than them) is not checked. One-line SfbenchError on the
    first cell that disagrees, is missing, or is not in the manifest."""
    checked = 0
    for task, entry in ((manifest or {}).get("tasks") or {}).items():
        sealed = (entry or {}).get("digests") if isinstance(entry, dict) else None
        if not isinstance(sealed, dict) or not isinstance(sealed.get("cells"), dict):
            continue
        rows = frame[frame["task"] == task]
        if rows.empty:
            continue  # a read filtered to other tasks
        got = task_digests(rows)["cells"]
        for cell, want in sorted(sealed["cells"].items()):
            have = got.get(cell)
            if have is None:
                raise SfbenchError(f"{where}: {task} cell {cell} is in the manifest ({want.get('episodes')} "
                                   "episodes) but not in the records: the store was altered")
            if have != want:
                raise SfbenchError(f"{where}: {task} cell {cell} does not match its manifest digest "
                                   f"({have['episodes']} episodes, {want.get('episodes')} sealed): the store "
                                   "was altered")
            checked += 1
        extra = sorted(set(got) - set(sealed["cells"]))
        if extra:
            raise SfbenchError(f"{where}: {task} cell {extra[0]} is in the records but not in the manifest: the "
                               "store was altered")
    return checked


def check_outcomes(frame: pd.DataFrame, where: str) -> None:
    """A record's outcome agrees with its trajectory: two records of one scene (task, condition,
    definition, scene fingerprint) whose executed actions are the same (``actions_digest``) must
    have the same success and steps, whoever the policy was (the simulation is deterministic).
    One-line SfbenchError naming both otherwise (an outcome edited without its trajectory)."""
    cols = ["task", "condition", "definition", "scene_fingerprint", "actions_digest"]
    if frame.empty or not set(cols) <= set(frame.columns):
        return
    known = frame[(frame["actions_digest"].fillna("") != "") & (frame["scene_fingerprint"].fillna("") != "")
                  & (frame["failure"].fillna("") == "")]
    if known.empty:
        return
    outcomes = known.groupby(cols)[["success", "steps"]].nunique()
    bad = outcomes[(outcomes["success"] > 1) | (outcomes["steps"] > 1)]
    if not bad.empty:
        task, cond, _, _, _ = bad.index[0]
        rows = known[(known[cols] == pd.Series(bad.index[0], index=cols)).all(axis=1)]
        said = "; ".join(f"{r.policy} seed {r.seed} episode {r.episode}: success={bool(r.success)} steps={r.steps}"
                         for r in rows.head(2).itertuples())
        raise SfbenchError(f"{where}: {task}/{cond}: two records of one scene with the same executed actions "
                           f"disagree on the outcome ({said}): a record was altered")


def verify_store(store, manifest: dict | None) -> int:
    """``verify`` each task's compacted file (``<store>/<task>.parquet``) against ``manifest``;
    remembered per file (size, mtime) within a process. Returns the cells checked."""
    from pathlib import Path

    checked = 0
    for task in sorted(((manifest or {}).get("tasks") or {})):
        path = Path(store) / f"{task}.parquet"
        if not path.is_file():
            entry = manifest["tasks"][task]
            if isinstance(entry, dict) and isinstance(entry.get("digests"), dict):
                raise SfbenchError(f"{store}: the manifest seals task {task} but {path.name} is missing")
            continue
        st = path.stat()
        checked += _verify_file(str(path.resolve()), st.st_size, st.st_mtime_ns, _freeze(manifest["tasks"][task]),
                                task, str(store))
    return checked


def _freeze(entry) -> str:
    import json

    return json.dumps((entry or {}).get("digests") if isinstance(entry, dict) else None, sort_keys=True)


_VERIFIED: dict = {}


def _verify_file(path: str, size: int, mtime_ns: int, sealed: str, task: str, where: str) -> int:
    import json

    import pyarrow.parquet as pq

    key = (path, size, mtime_ns, sealed)
    if key not in _VERIFIED:
        frame = pq.read_table(path, columns=["task", "condition", "policy", *FIELDS]).to_pandas()
        _VERIFIED[key] = verify(frame, {"tasks": {task: {"digests": json.loads(sealed)}}}, where)
    return _VERIFIED[key]
