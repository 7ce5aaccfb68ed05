"""Parsing of `sfbench` option values into what the core takes; each raises SfbenchError (one line)."""
from __future__ import annotations

import json
from typing import List, Optional

from robustbench_sf.errors import SfbenchError


def resolve_condition_name(condition: Optional[str], level: Optional[int]) -> str:
    if condition and level is not None:
        raise SfbenchError("give --condition or --level, not both")
    from robustbench_sf.protocol.definition import current

    return current().level(level) if level is not None else (condition or current().default_condition)


def parse_config_overrides(policy: str, items: List[str]) -> dict:
    """["key=value", ...] -> {key: value} for fields of ``policy``'s config (JSON values, else
    strings), each checked against its field's type and bounds (``config_check``)."""
    from robustbench_sf.registry import POLICIES
    from robustbench_sf.util.config_check import check_values

    if not items:
        return {}
    config_cls = getattr(POLICIES.get(policy, allow_import=True), "config_cls", None)
    known = set(getattr(config_cls, "__dataclass_fields__", {}))
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or key not in known:
            raise SfbenchError(f"--set {item!r}: expected KEY=VALUE with KEY one of {policy}'s config fields "
                               f"({', '.join(sorted(known)) or 'none'})")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return check_values(config_cls, out, "--set")


def parse_seeds(text: str) -> tuple[list[int], str | None]:
    """"42,43,44" -> ([42, 43, 44], note); duplicates are dropped (the note says so). Seeds are
    integers in [0, 2**32); none at all is an error (it would run nothing)."""
    try:
        seeds = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise SfbenchError(f"--seeds must be comma-separated integers, got {text!r}") from None
    if not seeds:
        raise SfbenchError(f"--seeds names no seed (got {text!r}); e.g. --seeds 42,43,44")
    bad = [s for s in seeds if not 0 <= s < 2**32]
    if bad:
        raise SfbenchError(f"--seeds must be in [0, 2**32), got {bad[0]}")
    unique = list(dict.fromkeys(seeds))
    note = f"--seeds: dropped duplicates, running {','.join(map(str, unique))}" if len(unique) < len(seeds) else None
    return unique, note


def cap_workers(workers: int) -> tuple[int, str | None]:
    """--workers capped at this machine's CPU count (note says so); non-positive is an error."""
    import os

    if workers <= 0:
        raise SfbenchError(f"--workers must be positive, got {workers}")
    cpus = os.cpu_count() or 1
    if workers > cpus:
        return cpus, f"--workers {workers} capped at this machine's {cpus} CPUs"
    return workers, None


def parse_pairs(items: List[str], option: str) -> list[tuple[str, str]]:
    """["A=x", "B=y"] -> [("A", "x"), ("B", "y")]; one-line error for anything else."""
    out = []
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise SfbenchError(f"{option} takes NAME=VALUE, got {item!r}")
        out.append((key.strip(), value.strip()))
    return out
