"""The shipped reference store: compacted records and the manifest that says what made each row.

Layout of a compacted store (``sfbench store compact``; ``results/reference/`` in the repository):

    <store>/<task>.parquet     every column of every current episode record of the task, one row
                               per episode, sorted by key (pandas, pyarrow or DuckDB read it as is)
    <store>/manifest.json      per task: the current definition id of each condition and, per
                               policy, the checkpoint content hash, its training config and profile,
                               demo set (count, image size, hash), training wall time, and the
                               package versions and CPU that made the records

The manifest, not file modification times, says which checkpoint and which condition definition
are current: copying or restoring a store cannot change a table. ``ResultsStore.read`` reads the
compacted files like per-episode ones, so every command that takes ``--results`` takes either.
"""
from __future__ import annotations

import json
import platform
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from robustbench_sf.errors import SfbenchError
from robustbench_sf.store.manifest import MANIFEST, MANIFEST_FORMAT, manifest_choices, read_manifest  # noqa: F401
from robustbench_sf.store.record import content_hash
from robustbench_sf.util.provenance import cpu_model


def _checkpoint_index(dirs: list[Path]) -> dict[str, Path]:
    from robustbench_sf.train.checkpoint import file_hash

    out = {}
    for d in dirs:
        for path in sorted(Path(d).rglob("*.safetensors")):
            if not path.name.endswith(".train.safetensors"):
                out.setdefault(file_hash(path), path)
    return out


def _training_info(path: Path | None) -> dict:
    """What the checkpoint header (and its epoch log) says about how it was made."""
    if path is None:
        return {"checkpoint_file": None, "note": "checkpoint file not found at compaction"}
    from robustbench_sf.train.checkpoint import read_meta

    meta = read_meta(path)
    train = meta.get("train") or {}
    info = {"checkpoint_bytes": path.stat().st_size, "config": meta.get("config"), "profile": train.get("profile"),
            "epochs": train.get("epochs"), "recipe": train.get("recipe"),
            "demos": {"hash": train.get("dataset_hash"), "image_size": train.get("image_size"),
                      "count": None}, "training_versions": train.get("versions")}
    if train.get("dataset"):  # a relative dataset path is relative to where training ran: the
        rel = Path(str(train["dataset"]))  # directory above checkpoints/TASK/ by default
        for data_meta in (rel / "meta.json", path.parents[2] / rel / "meta.json"):
            if data_meta.is_file():
                data = json.loads(data_meta.read_text())
                episodes = data.get("episodes")
                info["demos"]["count"] = len(episodes) if isinstance(episodes, (list, dict)) else None
                where = data.get("recorded_on")  # {cpu, blas, renderer}; absent for older demo sets
                if isinstance(where, dict):
                    info["demos"]["recorded_on"] = ", ".join(
                        f"OpenBLAS {where[k]}" if k == "blas" else str(where[k])
                        for k in ("cpu", "blas", "renderer") if where.get(k))
                if isinstance(data.get("digests"), dict):  # per column: which part of two demo sets differs
                    info["demos"]["digests"] = data["digests"]
                if isinstance(data.get("condition"), dict):  # recorded under a condition (a protocol variant)
                    info["demos"]["condition"] = data["condition"]
                break
    log = path.with_name(path.stem + ".log.jsonl")
    if log.is_file():  # the policy stage's epochs (a policy's own stage before it, e.g. CFM, not counted)
        seconds, step, spans = 0.0, 0, []
        batch = float((train.get("recipe") or {}).get("batch_size") or 0)
        for line in log.read_text().splitlines():
            try:
                row = json.loads(line)
                spans = _add_span(spans, row)
                # logs before epoch_s was written: steps x batch / samples per second
                seconds += float(row.get("epoch_s") or (row["step"] - step) * batch / row["samples_per_s"])
                step = row["step"]
            except (ValueError, KeyError, TypeError, ZeroDivisionError, AttributeError):
                continue
        info["training_wall_s"] = round(seconds, 1) if seconds else None
        info["trained_on"] = spans if any(sp["cpu"] for sp in spans) else None  # older logs: not recorded
    return info


def _add_span(spans: list[dict], row: dict) -> list[dict]:
    """Extend the run of epochs made on one machine from one source (a log line's ``machine`` and
    ``source``, ``robustbench_sf.util.provenance``), or start a new one: a resumed training can span two."""
    made = {"cpu": (row.get("machine") or {}).get("cpu"), "threads": (row.get("machine") or {}).get("threads"),
            **{k: (row.get("source") or {}).get(k) for k in ("commit", "clean", "code_hash")}}
    if spans and {k: v for k, v in spans[-1].items() if k != "epochs"} == made:
        spans[-1]["epochs"][1] = int(row["epoch"]) + 1
    else:
        spans.append({**made, "epochs": [int(row["epoch"]) + 1, int(row["epoch"]) + 1]})
    return spans


def left_out_lines(chosen: dict) -> list[str]:
    """What ``read_current`` left out of a store, one line per kind (empty when nothing was)."""
    lines = []
    if chosen.get("dropped"):
        lines.append(f"{chosen['dropped']} records of other checkpoints or older condition definitions left out")
    if chosen.get("old_format"):
        lines.append(f"{chosen['old_format']} records of an older record format left out (never pooled or "
                     "paired with this format's)")
    return lines


def compact(results: str | Path, out: str | Path, tasks: list[str] | None = None,
            checkpoint_dirs: list[Path] | None = None, conditions_file: str | Path | None = None,
            notes: list[str] | None = None) -> dict:
    """Write the current records of ``results`` (one checkpoint per policy, one definition per
    condition: ``read_current``) as ``<out>/<task>.parquet`` plus ``<out>/manifest.json``; tasks
    already in ``out`` and not named keep their file and manifest entry, and a policy whose
    checkpoint file is not at hand keeps what ``out``'s manifest said made it (same checkpoint id).
    Returns the manifest; ``notes`` (when given) receives a line per kind of record left out
    (other checkpoints, older condition definitions, an older record format), as ``table`` says them."""
    from robustbench_sf.protocol.conditions import read_current
    from robustbench_sf.store.results import COLUMNS, KEY, RECORD_FORMAT

    src, dst = Path(results).resolve(), Path(out).resolve()
    if dst == src or src in dst.parents:
        raise SfbenchError(f"--out {out} is inside --results {results}: the compacted files would become records "
                           "of the store they come from; write to a directory outside it")
    if Path(out).exists() and not Path(out).is_dir():
        raise SfbenchError(f"--out {out} exists and is not a directory: a compacted store is a directory")
    frame, chosen = read_current(results, conditions_file, task=tasks)
    if frame.empty:
        raise SfbenchError(f"no current records{f' for {tasks}' if tasks else ''} in {results}")
    if notes is not None:
        notes += left_out_lines(chosen)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    manifest = read_manifest(out) or {"format": MANIFEST_FORMAT, "record_format": RECORD_FORMAT, "tasks": {}}
    if manifest.get("record_format") != RECORD_FORMAT:
        raise SfbenchError(f"{out} holds records of format {manifest.get('record_format')}, not {RECORD_FORMAT}: "
                           f"compact into a new directory")
    index = _checkpoint_index(checkpoint_dirs or [])
    for task, rows in frame.groupby("task"):
        rows = rows.sort_values(list(KEY))[list(COLUMNS)].reset_index(drop=True)
        _atomic_parquet(pa.Table.from_pandas(rows, preserve_index=False), out / f"{task}.parquet")
        versions = sorted({v for v in rows["versions"]})
        entry = {"episodes": int(len(rows)),
                 "conditions": {c: d for (t, c), d in sorted(chosen["definitions"].items()) if t == task},
                 "policies": {}, "record_versions": [json.loads(v) for v in versions if v]}
        prior = (manifest["tasks"].get(task) or {}).get("policies") or {}
        for pol, g in rows.groupby("policy"):
            ckpt = chosen["checkpoints"][task, pol]
            found = index.get(content_hash(ckpt))  # an id may carry an evaluation setting after the hash
            if ckpt != "none" and found is None and (prior.get(pol) or {}).get("checkpoint") == ckpt:
                info = {k: v for k, v in prior[pol].items() if k not in ("checkpoint", "episodes")}  # kept
            else:
                info = _training_info(found) if ckpt != "none" else {}
                if (prior.get(pol) or {}).get("checkpoint") == ckpt and prior[pol].get("declared"):
                    info["declared"] = prior[pol]["declared"]  # a declaration holds for its checkpoint only
            entry["policies"][pol] = {"checkpoint": ckpt, "episodes": int(len(g)), **info}
        from robustbench_sf.store.digest import task_digests
        entry["digests"] = task_digests(rows)
        entry["machine"] = {"cpu": cpu_model(), "platform": platform.platform(), "python": platform.python_version(),
                            "note": "the machine that compacted the store"}
        manifest["tasks"][task] = entry
    text = json.dumps(manifest, indent=1, sort_keys=True, default=str) + "\n"
    _atomic_text(text, out / MANIFEST)
    return manifest


def _atomic_parquet(table: pa.Table, path: Path) -> None:
    from robustbench_sf.util.atomic import atomic_write

    atomic_write(path, lambda tmp: pq.write_table(table, tmp, compression="zstd"))


def _atomic_text(text: str, path: Path) -> None:
    from robustbench_sf.util.atomic import atomic_write_text

    atomic_write_text(path, text)


def declare(out: str | Path, task: str, policies: list[str], commit: str, cpu: str | None,
            threads: int | None, evidence: str) -> dict:
    """Record in ``out``'s manifest what made rows whose training log predates the log's machine
    and source fields: ``declared`` = {commit, cpu, threads, evidence} per (task, policy), kept
    by later compactions while the row's checkpoint stays the same. A logged ``trained_on`` always
    wins over a declaration on the pages. Returns the manifest."""
    manifest = read_manifest(out)
    if manifest is None:
        raise SfbenchError(f"{out} has no {MANIFEST}: compact a store into it first")
    entry = manifest["tasks"].get(task)
    if entry is None:
        raise SfbenchError(f"{out} has no task '{task}' (it has {', '.join(sorted(manifest['tasks'])) or 'none'})")
    unknown = [p for p in policies if p not in entry["policies"]]
    if unknown or not policies:
        raise SfbenchError(f"{out}: task '{task}' has no row {', '.join(unknown) or '(none named)'} "
                           f"(it has {', '.join(sorted(entry['policies']))})")
    if not (7 <= len(commit) <= 40 and all(c in "0123456789abcdef" for c in commit)):
        raise SfbenchError(f"--commit must be a git commit id (7-40 hex digits), not '{commit}'")
    if threads is not None and threads < 1:
        raise SfbenchError(f"--threads must be a positive number of torch threads, got {threads}")
    if cpu is not None and (not cpu.strip() or any(c in cpu for c in "|\n\r`")):
        raise SfbenchError(f"--cpu must be a CPU model name on one line without '|' or '`', got {cpu!r}")
    if not evidence.strip():
        raise SfbenchError("--evidence must say how the commit and CPU are known (e.g. the landing commit)")
    for pol in policies:
        entry["policies"][pol]["declared"] = {"commit": commit, "cpu": cpu, "threads": threads,
                                              "evidence": evidence.strip()}
    _atomic_text(json.dumps(manifest, indent=1, sort_keys=True, default=str) + "\n", Path(out) / MANIFEST)
    return manifest


def made_by(info: dict) -> str:
    """A row's 'trained on' cell: the training log's spans, else its declaration marked as such."""
    if info.get("trained_on") or not info.get("declared"):
        return trained_on(info.get("trained_on"))
    d = info["declared"]
    threads = f", {d['threads']} thread{'s' if d['threads'] != 1 else ''}" if d.get("threads") else ""
    return f"{d.get('cpu') or 'CPU not recorded'}{threads}, {d['commit'][:7]} (declared, not logged)"


def trained_on(spans: list[dict] | None) -> str:
    """'AMD EPYC, 1 thread, 47d8f89' per run of epochs (with the epochs when there are several);
    '-' for a checkpoint whose training log predates this record."""
    if not spans:
        return "-"

    def one(sp: dict) -> str:
        if sp["commit"]:
            source = sp["commit"][:7] + ("+edits" if sp["clean"] is False else "")
        else:
            source = f"code {sp['code_hash']}"
        threads = f"{sp['threads']} thread{'s' if sp['threads'] != 1 else ''}"
        return f"{sp['cpu'] or '?'}, {threads}, {source}"
    if len(spans) == 1:
        return one(spans[0])
    return "; ".join(f"epochs {sp['epochs'][0]}-{sp['epochs'][1]}: {one(sp)}" for sp in spans)


def provenance_lines(manifest: dict | None, task: str) -> list[str]:
    """A results page's 'what made each row' section, from the manifest (empty without one)."""
    entry = (manifest or {}).get("tasks", {}).get(task)
    if not entry:
        return []
    lines = ["## What made each row", "", "| policy | checkpoint | profile | demos (n, px, hash) | epochs "
             "| training wall | checkpoint size | trained on |", "|---|---|---|---|---|---|---|---|"]
    for pol, info in sorted(entry["policies"].items()):
        demos = info.get("demos") or {}
        wall = info.get("training_wall_s")
        size = info.get("checkpoint_bytes")
        where = f" (recorded on {demos['recorded_on']})" if demos.get("recorded_on") else ""
        lines.append(f"| {pol} | {info['checkpoint']} | {info.get('profile') or '-'} | "
                     f"{demos.get('count') or '-'}, {demos.get('image_size') or '-'}, {demos.get('hash') or '-'}"
                     f"{where} | "
                     f"{info.get('epochs') or '-'} | {f'{wall / 60:.0f} min' if wall else '-'} | "
                     f"{f'{size / 1e6:.1f} MB' if size else '-'} | {made_by(info)} |")
    declared = [(pol, info["declared"]) for pol, info in sorted(entry["policies"].items())
                if info.get("declared") and not info.get("trained_on")]
    if declared:
        lines += ["", "Rows trained before the training log named its machine and commit carry a declaration "
                  "(`sfbench store declare`), with how it is known:", ""]
        lines += [f"- {pol}: {d['evidence']}" for pol, d in declared]
    versions = entry.get("record_versions") or []
    if versions:
        v = versions[0]
        lines += ["", "Records made with " + ", ".join(f"{k} {v[k]}" for k in sorted(v)) + "."]
    return lines + [""]

