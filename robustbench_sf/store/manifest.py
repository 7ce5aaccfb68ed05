"""A reference store's manifest (``manifest.json``): read it, and what it says is current. A leaf
module: the record readers (``conditions.read_current``) and the writer (``reference``) both use it."""
from __future__ import annotations

import json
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
    return doc


def manifest_choices(manifest: dict) -> tuple[dict, dict]:
    """(task, condition) -> definition id, and (task, policy) -> checkpoint id, as the manifest names them."""
    defs, ckpts = {}, {}
    for task, entry in manifest["tasks"].items():
        for cond, definition in (entry.get("conditions") or {}).items():
            defs[task, cond] = str(definition)
        for pol, info in (entry.get("policies") or {}).items():
            ckpts[task, pol] = str(info["checkpoint"])
    return defs, ckpts
