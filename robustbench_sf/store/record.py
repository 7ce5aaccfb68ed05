"""The episode record's schema, declared once: the store's columns (and their order), the fields an
episode produces, the fields the run adds and the key all come from ``SCHEMA``.

A record is one row per episode: the key (what was run), what the episode did (``episode``), what
the run adds (``run``), and the record format the store stamps (``store``).
"""
from __future__ import annotations

from dataclasses import dataclass

RECORD_FORMAT = "sfbench-episode-3"
"""3: common random numbers (a policy's and a perturbation's streams no longer depend on the
condition, ``seeding``), fixed-row batched inference (a record is a function of its key), and the
``scene_fingerprint`` / ``actions_digest`` columns. Records of an older format are never pooled or
paired with these: reading leaves them out and counts them (``ResultsStore.read``)."""
OLD_FORMATS = ("sfbench-episode-1", "sfbench-episode-2")


@dataclass(frozen=True)
class Field:
    name: str
    source: str
    """``key``, ``episode`` (the rollout fills it), ``run`` (the runner adds it) or ``store``."""
    doc: str


SCHEMA = (
    Field("task", "key", "task name"),
    Field("condition", "key", "condition name"),
    Field("definition", "key", "the condition's definition id (its perturbations and the task version)"),
    Field("policy", "key", "the name records are keyed by"),
    Field("checkpoint", "key", "the checkpoint's content hash (or the policy's id when it has none); a "
          "websocket client's ends in `:delta` for delta actions and `:server-noise` when the server "
          "draws noise of its own, not the episode's keyed stream; `:action_steps_N` when the run set how "
          "many actions of each chunk the policy executes (`run --action-steps`)"),
    Field("seed", "key", "rollout seed"),
    Field("episode", "key", "episode index within the seed"),
    Field("success", "episode", "the task's success test held at some control step"),
    Field("success_end", "episode", "it held at the last step"),
    Field("steps", "episode", "control steps run"),
    Field("wall_s", "episode", "wall-clock seconds of the episode"),
    Field("infer_ms_mean", "episode", "mean time (ms) of the policy calls the episode waited on"),
    Field("infer_ms_p90", "episode", "their 90th percentile (ms)"),
    Field("failure", "episode", "why the episode faulted (empty when it did not)"),
    Field("params", "episode", "what each perturbation drew (JSON)"),
    Field("versions", "run", "package versions (JSON)"),
    Field("batch", "run", "episodes stepped in lockstep with this one (`sfbench run --batch`)"),
    Field("scene_fingerprint", "episode", "the initial scene's digest (None when the scene could not be set up)"),
    Field("actions_digest", "episode", "every executed action's digest"),
    Field("format", "store", "the record format (RECORD_FORMAT)"),
)
KEY = tuple(f.name for f in SCHEMA if f.source == "key")
COLUMNS = tuple(f.name for f in SCHEMA)
EPISODE_FIELDS = tuple(f.name for f in SCHEMA if f.source == "episode")
RUN_FIELDS = tuple(f.name for f in SCHEMA if f.source == "run")
OPTIONAL_EPISODE_FIELDS = ("scene_fingerprint", "actions_digest")
"""Absent from the record of an episode that ended before its scene was set up."""


def episode_record(**values) -> dict:
    """What one episode did, as a record's ``episode`` fields; a field outside the schema, or a
    missing required one, is a programming error (ValueError)."""
    unknown = set(values) - set(EPISODE_FIELDS)
    missing = set(EPISODE_FIELDS) - set(values) - set(OPTIONAL_EPISODE_FIELDS)
    if unknown or missing:
        raise ValueError(f"episode record: unknown fields {sorted(unknown)}, missing {sorted(missing)}")
    return {name: values[name] for name in EPISODE_FIELDS if name in values}


def with_run_fields(record: dict, **values) -> dict:
    """``record`` with the fields the run adds (``versions``, ``batch``) set."""
    unknown = set(values) - set(RUN_FIELDS)
    if unknown:
        raise ValueError(f"run fields: unknown {sorted(unknown)}")
    record.update(values)
    return record


def content_hash(checkpoint_id: str) -> str:
    """The file hash a record's checkpoint id starts with: an id may carry what the evaluation or
    the wire changed after it (``:action_steps_N``, ``:delta``, ``:server-noise``)."""
    return checkpoint_id.split(":", 1)[0]
