"""A reference store's manifest (``manifest.json``): read it, and what it says is current. A leaf
module: the record readers (``conditions.read_current``) and the writer (``reference``) both use it."""
from __future__ import annotations

import json
import numbers
import re
from pathlib import Path

from robustbench_sf.errors import SfbenchError

MANIFEST = "manifest.json"
MANIFEST_FORMAT = "sfbench-reference-1"


def read_manifest(store: str | Path) -> dict | None:
    """The store's manifest, or None when it has none (a per-episode store of runs in progress)."""
    path = Path(store) / MANIFEST
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise SfbenchError(f"{path}: not a JSON manifest ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != MANIFEST_FORMAT or not isinstance(doc.get("tasks"), dict):
        raise SfbenchError(f"{path}: not an sfbench reference manifest (format {MANIFEST_FORMAT})")
    problem = _schema_problem(doc)
    if problem:
        raise SfbenchError(f"{path}: {problem} (not a manifest sfbench wrote: was it edited? compact the store again)")
    return doc


_NAME = re.compile(r"\A(?!\.)[A-Za-z0-9_.:-]{1,128}\Z")


def _kind(value) -> str:
    return "null" if value is None else type(value).__name__


def _count(value) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool) and value >= 0


def _schema_problem(doc: dict) -> str | None:
    """What is wrong with a manifest's shape, or None. Every field a reader uses is checked here, once,
    so that a forged manifest is one line naming the field, never a traceback where it is first read:
    per task a table with ``conditions`` (name -> definition id), ``policies`` (name -> a table with a
    ``checkpoint`` id), ``episodes`` (a count) and ``digests`` (``cells``: "condition/policy" ->
    {digest, episodes}); a task without digests could be edited unnoticed, so it is refused."""
    for task, entry in doc["tasks"].items():
        where = f"tasks.{task}"
        if not _NAME.match(task):
            return f"task {task!r} is not a valid name (letters, digits, _ . : -)"
        if not isinstance(entry, dict):
            return f"{where} must be a table, got {_kind(entry)}"
        conditions, policies, digests = entry.get("conditions"), entry.get("policies"), entry.get("digests")
        if not isinstance(conditions, dict) or not all(
                _NAME.match(str(c)) and isinstance(d, str) for c, d in conditions.items()):
            return f"{where}.conditions must be a table of condition -> definition id, got {_kind(conditions)}"
        if not isinstance(policies, dict):
            return f"{where}.policies must be a table of policy -> entry, got {_kind(policies)}"
        for pol, info in policies.items():
            if not _NAME.match(pol) or not isinstance(info, dict):
                return f"{where}.policies.{pol} must be a table, got {_kind(info)}"
            if not isinstance(info.get("checkpoint"), str) or not _NAME.match(info["checkpoint"]):
                return f"{where}.policies.{pol}.checkpoint must be a checkpoint id, got {info.get('checkpoint')!r}"
            for field in ("config", "declared", "demos"):
                if field in info and info[field] is not None and not isinstance(info[field], dict):
                    return f"{where}.policies.{pol}.{field} must be a table, got {_kind(info[field])}"
        if not _count(entry.get("episodes")):
            return f"{where}.episodes must be a count of episodes, got {entry.get('episodes')!r}"
        cells = digests.get("cells") if isinstance(digests, dict) else None
        if not isinstance(cells, dict) or not all(
                isinstance(c, dict) and isinstance(c.get("digest"), str) and _count(c.get("episodes"))
                for c in cells.values()):
            return f"{where}.digests must hold a digest per cell (cells: condition/policy -> digest, episodes)"
    return None


def manifest_choices(manifest: dict) -> tuple[dict, dict]:
    """(task, condition) -> definition id, and (task, policy) -> checkpoint id, as the manifest names them."""
    defs, ckpts = {}, {}
    for task, entry in manifest["tasks"].items():
        for cond, definition in (entry.get("conditions") or {}).items():
            defs[task, cond] = str(definition)
        for pol, info in (entry.get("policies") or {}).items():
            ckpts[task, pol] = str(info["checkpoint"])
    return defs, ckpts
