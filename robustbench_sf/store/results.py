"""The results store: one parquet file per finished episode, written atomically.

Layout: ``<root>/<task>/<condition>/<definition>/<policy>/<checkpoint>/seed<seed>/ep<index>.parquet``
(``definition``: the id of what the condition and the task config do, ``conditions.definition_id``;
``checkpoint``: the checkpoint file's content hash). A file
exists only once its episode finished (temp file + rename), so a run killed at any moment, even by
SIGKILL, resumes by skipping the files that exist: nothing finished is lost or duplicated.
"""
from __future__ import annotations

import json
import numbers
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from robustbench_sf.errors import SfbenchError
from robustbench_sf.store.record import COLUMNS, KEY, OLD_FORMATS, RECORD_FORMAT  # noqa: F401 (the store's names)
from robustbench_sf.util.atomic import atomic_write, atomic_write_text

_COMPONENT = re.compile(r"\A(?!\.)[A-Za-z0-9_.:-]{1,128}\Z")
"""A key field that becomes a directory name: no separators, no leading dot (``..``, hidden)."""


@dataclass(frozen=True)
class EpisodeKey:
    task: str
    condition: str
    definition: str
    policy: str
    checkpoint: str
    seed: int
    episode: int


class ResultsStore:
    """Every file under ``root`` is read and written here, and only real paths inside it: a link
    anywhere below the root (a ``seed42/`` pointing elsewhere, a record or ``.current`` file that is
    a symlink) is refused in one line, so the store never writes or reads through one. The root
    itself may be a link."""

    def __init__(self, root: str | Path = "results/runs"):
        self.root = Path(root)

    def inside(self, path: Path) -> Path:
        """``path`` (under the root) if no existing component of it below the root is a link; a
        one-line ``SfbenchError`` otherwise."""
        rel = path.relative_to(self.root)
        probe = self.root
        for part in rel.parts:
            probe = probe / part
            if probe.is_symlink():
                raise SfbenchError(f"{probe} is a link; a results store reads and writes only real paths inside "
                                   f"{self.root} (replace the link with a directory or file)")
            if not probe.exists():
                break
        return path

    @property
    def videos(self) -> Path:
        """Where rollout videos go: ``videos/`` beside the store (``<root>/../videos``)."""
        return self.root.parent

    def sequential_marker(self, task: str, condition: str, rule: str) -> Path:
        """Where ``run --until-decided`` / ``--until-halfwidth`` says what stopped a cell."""
        return self.inside(self.root / ".sequential" / task / condition / (rule.replace(":", "__") + ".json"))

    def sequential_markers(self, task: str) -> list[Path]:
        base = self.root / ".sequential" / task
        return [self.inside(p) for p in sorted(base.glob("*/*.json"))] if base.is_dir() else []

    def path(self, key: EpisodeKey) -> Path:
        """Where ``key``'s record lives; every key field that becomes a path component must be a
        plain name (one-line error otherwise: no ``..``, ``/``, absolute path or newline)."""
        for field in ("task", "condition", "definition", "policy", "checkpoint"):
            value = getattr(key, field)
            if not isinstance(value, str) or not _COMPONENT.match(value):
                raise SfbenchError(f"record key {field} {value!r} is not a valid name (letters, digits, _ . : -)")
        if not all(isinstance(getattr(key, f), numbers.Integral) and getattr(key, f) >= 0 for f in ("seed", "episode")):
            raise SfbenchError(f"record key seed/episode must be non-negative integers: {key.seed!r}/{key.episode!r}")
        return self.inside(self.root / key.task / key.condition / key.definition / key.policy.replace(":", "_")
                           / key.checkpoint / f"seed{key.seed}" / f"ep{key.episode:05d}.parquet")

    def name_current(self, task: str, policy: str, checkpoint: str) -> None:
        """Say explicitly that ``checkpoint`` is ``policy``'s current one on ``task`` (the newest run
        names it; ``select_current`` keeps it): ``<root>/.current/<task>/<policy>`` holds the id."""
        atomic_write_text(self.inside(self.root / ".current" / task / policy.replace(":", "_")), checkpoint + "\n")

    def note_config(self, checkpoint: str, config: dict) -> None:
        """Keep the config of checkpoint ``checkpoint`` (its header's) beside the records
        (``<root>/.configs/<id>.json``): a table row's steps and traits come from it, not from
        whatever the policy class's defaults are today."""
        if not _COMPONENT.match(checkpoint):
            return
        note = self.inside(self.root / ".configs" / f"{checkpoint}.json")
        atomic_write_text(note, json.dumps(config, sort_keys=True))

    def noted_configs(self) -> dict[str, dict]:
        """checkpoint id -> the config ``note_config`` kept (unreadable notes are skipped)."""
        out = {}
        base = self.root / ".configs"
        for path in sorted(base.glob("*.json")) if base.is_dir() else []:
            self.inside(path)
            try:
                doc = json.loads(path.read_text())
            except (OSError, ValueError, RecursionError):
                continue
            if isinstance(doc, dict):
                out[path.stem] = doc
        return out

    def named_current(self) -> dict[tuple[str, str], str]:
        """(task, policy) -> the checkpoint the last run of it named (``name_current``)."""
        out = {}
        base = self.root / ".current"
        if base.is_dir():
            for path in base.glob("*/*"):
                if not path.name.startswith(".") and self.inside(path).is_file():
                    try:
                        out[path.parent.name, path.name] = path.read_text().strip()
                    except UnicodeDecodeError:
                        raise SfbenchError(f"{path} is not a checkpoint id sfbench wrote (not text); remove it "
                                           "or name the checkpoint with --checkpoint") from None
        return out

    def has(self, key: EpisodeKey) -> bool:
        return self.path(key).exists()

    def check_writable(self) -> None:
        """One-line error, before any episode runs, if the store cannot take records."""
        if self.root.exists() and not self.root.is_dir():
            raise SfbenchError(f"results store {self.root} is a file, not a directory")
        probe = self.root / f".write-test.{os.getpid()}"
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            probe.write_bytes(b"")
            probe.unlink()
        except OSError as exc:
            raise SfbenchError(f"results store {self.root} is not writable ({exc.strerror or exc})") from None

    def status(self, key: EpisodeKey) -> str:
        """"missing", "done", "fault" (a recorded fault: crash, timeout, bad action...) or "corrupt"."""
        path = self.path(key)
        if not path.exists():
            return "missing"
        try:
            table = pq.read_table(path, columns=["failure", "format"])
            if table.column("format")[0].as_py() != RECORD_FORMAT:
                return "corrupt"
            return "fault" if table.column("failure")[0].as_py() else "done"
        except (pa.ArrowInvalid, OSError, KeyError, IndexError):
            return "corrupt"

    def quarantine(self, key: EpisodeKey) -> Path:
        """Move a corrupt record aside to ``<root>/.corrupt/...`` (never deleted) so it is re-run."""
        path = self.path(key)
        dest = self.inside(self.root / ".corrupt" / path.relative_to(self.root))
        dest.parent.mkdir(parents=True, exist_ok=True)
        os.replace(path, dest.with_name(f"{dest.stem}.{int(time.time())}{dest.suffix}"))
        return dest

    def write(self, key: EpisodeKey, record: dict) -> Path:
        """Atomically write one episode's record (the key fields are taken from ``key``)."""
        row = {**{k: record.get(k) for k in COLUMNS}, **key.__dict__, "format": RECORD_FORMAT}
        row["params"] = json.dumps(record.get("params", {}), sort_keys=True, default=float)
        row["versions"] = json.dumps(record.get("versions", {}), sort_keys=True)
        row["failure"] = record.get("failure") or ""
        table = pa.Table.from_pylist([row])
        return atomic_write(self.path(key), lambda tmp: pq.write_table(table, tmp))

    def files(self) -> Iterable[Path]:
        """Every record file (``*.parquet`` outside dot-directories), walked without following
        links: a linked directory or file below the root is refused (``inside``), never skipped."""
        found = []
        for top, dirs, names in os.walk(self.root):
            dirs[:] = sorted(d for d in dirs if not d.startswith("."))
            for name in dirs + names:  # the walk reached ``top`` through real directories only
                if os.path.islink(os.path.join(top, name)):
                    self.inside(Path(top) / name)  # raises, naming the link
            found += [Path(top) / n for n in names if n.endswith(".parquet") and not n.startswith(".")]
        return sorted(p for p in found if p.is_file())

    def _check_rows(self, path: Path, rows: list[dict]) -> None:
        """A record's content must agree with where it lies: an episode file holds the one episode
        its path names; success is a boolean and seed/episode are integers; no episode is in the
        store twice (``read``). One-line error otherwise (a copied or forged file)."""
        def integer(v) -> bool:
            return isinstance(v, numbers.Integral) and not isinstance(v, bool)

        for r in rows:
            if not isinstance(r.get("success"), bool) or not (integer(r.get("seed")) and integer(r.get("episode"))):
                raise SfbenchError(f"{path}: a record without a boolean success or an integer seed and episode "
                                   f"(success={r.get('success')!r}, seed={r.get('seed')!r}); not one sfbench wrote")
        for r in rows:
            for field in ("task", "condition", "definition", "policy", "checkpoint"):
                value = r.get(field)
                if not isinstance(value, str) or not _COMPONENT.match(value):
                    raise SfbenchError(f"{path}: a record whose {field} {value!r} is not a valid name (letters, "
                                       "digits, _ . : -); not one sfbench wrote")
            if r.get("batch") is not None and not (integer(r["batch"]) and r["batch"] >= 1):
                raise SfbenchError(f"{path}: a record whose batch {r['batch']!r} is not a positive integer; "
                                   "not one sfbench wrote")
        parts = path.relative_to(self.root).parts
        if len(parts) == 7:
            want = self.path(EpisodeKey(*(rows[0][k] for k in KEY))) if len(rows) == 1 else None
            if want is None or want.resolve() != path.resolve():
                said = ", ".join(f"{k}={rows[0].get(k)!r}" for k in ("policy", "condition", "seed", "episode"))
                raise SfbenchError(f"{path}: its content ({len(rows)} rows; {said}) is not the episode its path names "
                                   f"(a copied or edited record); move it out of the store")

    def read(self, **filters) -> pd.DataFrame:
        """Every record (optionally filtered by key fields) as a DataFrame, one row per episode:
        the per-episode files and any compacted file (many rows, ``compact``) alike. Records of an
        older format are left out; ``frame.attrs["old_format"]`` counts them. A corrupt or foreign
        file is a one-line error naming it; other files are not touched."""
        rows, written, old = [], [], 0
        for path in self.files():
            try:
                table = pq.read_table(path)
            except (pa.ArrowInvalid, OSError) as exc:
                raise SfbenchError(f"corrupt results file {path}: {exc}") from exc
            if "format" not in table.column_names or table.num_rows == 0:
                raise SfbenchError(f"{path} is not an sfbench episode record (foreign file in the results store)")
            formats = set(table.column("format").to_pylist())
            if formats <= set(OLD_FORMATS):
                old += table.num_rows
                continue
            if formats != {RECORD_FORMAT}:
                raise SfbenchError(f"{path} is not an sfbench episode record (foreign file in the results store)")
            got = table.select([c for c in COLUMNS if c in table.column_names]).to_pylist()
            self._check_rows(path, got)
            rows.extend(got)
            written.extend([path.stat().st_mtime] * table.num_rows)
        frame = pd.DataFrame(rows, columns=list(COLUMNS))
        twice = frame.duplicated(list(KEY), keep=False)
        if twice.any():
            k = frame[twice].iloc[0]
            raise SfbenchError(f"{self.root}: two records of one episode ({k['task']}/{k['condition']}/{k['policy']} "
                               f"seed {k['seed']} episode {k['episode']}); a store holds each episode once")
        frame["batch"] = pd.to_numeric(frame["batch"]).fillna(1).astype(int)
        frame["written"] = written  # file mtime (s): only where no manifest names the checkpoint
        for k, v in filters.items():
            if v is not None:
                frame = frame[frame[k].isin(v if isinstance(v, (list, tuple, set)) else [v])]
        frame = frame.reset_index(drop=True)
        frame.attrs["old_format"] = old
        return frame


def select_current(frame: pd.DataFrame, definitions: dict[tuple[str, str], str] | None = None,
                   checkpoints: dict[str, str] | None = None) -> tuple[pd.DataFrame, dict]:
    """One condition definition per (task, condition) and one checkpoint per (task, policy), so a
    cell never pools episodes of an edited condition or of a retrained policy.

    ``definitions``: (task, condition) -> the definition id to keep (the current one); a condition
    not in it keeps its newest definition. ``checkpoints``: policy or (task, policy) -> checkpoint
    id to keep (what the user, the store's manifest or its last run named); other policies keep the
    checkpoint with the newest record (file time: only for stores that name nothing). Returns the
    kept rows and what was chosen:
    {"definitions": {(task, condition): id}, "checkpoints": {(task, policy): id}, "dropped": n,
    "old_format": records of an older format that the read left out}."""
    old = int(frame.attrs.get("old_format", 0))
    if frame.empty:
        return frame, {"definitions": {}, "checkpoints": {}, "dropped": 0, "old_format": old}
    definitions, checkpoints = definitions or {}, checkpoints or {}
    chosen_defs, chosen_ckpts = {}, {}
    for (task, cond), g in frame.groupby(["task", "condition"]):
        want = definitions.get((task, cond))
        chosen_defs[task, cond] = want if want is not None else g.groupby("definition")["written"].max().idxmax()
    for (task, pol), g in frame.groupby(["task", "policy"]):
        chosen_ckpts[task, pol] = (checkpoints.get(pol) or checkpoints.get((task, pol))
                                   or g.groupby("checkpoint")["written"].max().idxmax())
    keep = frame.apply(lambda r: r["definition"] == chosen_defs[r["task"], r["condition"]]
                       and r["checkpoint"] == chosen_ckpts[r["task"], r["policy"]], axis=1)
    out = frame[keep].reset_index(drop=True)
    out.attrs["old_format"] = old
    return out, {"definitions": chosen_defs, "checkpoints": chosen_ckpts, "dropped": int(len(frame) - len(out)),
                 "old_format": old}
