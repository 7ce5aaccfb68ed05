"""Policy config values from outside (``--set``, a checkpoint header) checked before anything is built.

Each value must have its field's type (the type of the field's default: int, float, str, bool,
tuple), be finite, and integers must lie in [0, ``MAX_INT``]; the model such a config describes
is then sized on PyTorch's ``meta`` device (no memory) and refused above ``MAX_PARAMS``
parameters, so a header asking for ``dit_dim=1000000`` is one line, not an 8 TB allocation.
"""
from __future__ import annotations

import dataclasses
import math

from robustbench_sf.errors import SfbenchError

MAX_INT = 65536
MAX_PARAMS = 2_000_000_000


def check_values(config_cls: type, values: dict, where: str) -> dict:
    """``values`` (field -> value) checked against ``config_cls``'s fields; lists become tuples.
    Raises SfbenchError naming ``where`` and the field."""
    fields = {f.name: f for f in dataclasses.fields(config_cls)}
    defaults = config_cls()
    out = {}
    for key, value in values.items():
        if key not in fields:
            raise SfbenchError(f"{where}: unknown config field {key!r} (valid: {', '.join(sorted(fields))})")
        default = getattr(defaults, key)
        out[key] = _checked(key, value, default, where)
    return out


def _checked(key: str, value, default, where: str):
    def bad(what: str):
        return SfbenchError(f"{where}: {key}={value!r} {what}")

    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise bad("must be true or false")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad("must be an integer")
        if not 0 <= value <= MAX_INT:
            raise bad(f"must be in [0, {MAX_INT}]")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise bad("must be a finite number")
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise bad("must be a string")
        return value
    if isinstance(default, (tuple, list)):
        if not isinstance(value, (tuple, list)):
            raise bad("must be a list")
        return tuple(_checked(key, v, default[0], where) if default else v for v in value)
    if default is None:  # optional field (e.g. a weights path): strings and numbers only
        if value is not None and not isinstance(value, (str, int, float)):
            raise bad("must be a string or a number")
        return value
    return value


def check_model_size(policy_cls, config, where: str) -> None:
    """Refuse a config whose model has more than MAX_PARAMS parameters, sized without memory on
    the ``meta`` device. A model that cannot be built there is not sized (it is built for real)."""
    import torch

    try:
        with torch.device("meta"):
            model = policy_cls(config, device="meta").model
    except Exception:  # noqa: BLE001  (sizing is a guard, not a requirement)
        return
    n = sum(p.numel() for p in model.parameters())
    if n > MAX_PARAMS:
        raise SfbenchError(f"{where}: the config describes a {n / 1e9:.1f} G-parameter model "
                           f"(limit {MAX_PARAMS / 1e9:.0f} G); refusing to build it")
