"""Parsing of `sfbench` option values into what the core takes; each raises SfbenchError (one line)."""
from __future__ import annotations

import json
from typing import List, Optional

from robustbench_sf.errors import SfbenchError


def resolve_condition_name(condition: Optional[str], level: Optional[int]) -> str:
    if condition and level is not None:
        raise SfbenchError("give --condition or --level, not both")
    return f"level{level}" if level is not None else (condition or "level0")


def parse_config_overrides(policy: str, items: List[str]) -> dict:
    """["key=value", ...] -> {key: value} for fields of ``policy``'s config (JSON values, else strings)."""
    from robustbench_sf.registry import POLICIES

    if not items:
        return {}
    fields = getattr(POLICIES.get(policy), "config_cls", None)
    known = set(getattr(fields, "__dataclass_fields__", {}))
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
    return out


def parse_seeds(text: str) -> list[int]:
    try:
        return [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise SfbenchError(f"--seeds must be comma-separated integers, got {text!r}") from None


def parse_pairs(items: List[str], option: str) -> list[tuple[str, str]]:
    """["A=x", "B=y"] -> [("A", "x"), ("B", "y")]; one-line error for anything else."""
    out = []
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise SfbenchError(f"{option} takes NAME=VALUE, got {item!r}")
        out.append((key.strip(), value.strip()))
    return out
