"""Digests that make an episode record checkable: what scene it started from, what it executed.

``scene_fingerprint``: 16 hex of the initial MuJoCo physics state (after placement and every
perturbation's reset draws) and of everything drawn for the scene, each float rounded to
``DECIMALS`` places (1 um, 1 urad) so that the last bits of another CPU's arithmetic do not change
it, while another placement, another MuJoCo/robosuite model or another perturbation draw does.
Two records with the same key and fingerprint started from the same scene: only those are paired
with the shipped reference.

``ActionDigest``: 16 hex of every executed action's float32 bytes in order. Two records of one key
with equal digests executed the same trajectory, bit for bit (the determinism check).
"""
from __future__ import annotations

import hashlib
import json

import numpy as np

DECIMALS = 6


def _rounded(value):
    if isinstance(value, dict):
        return {str(k): _rounded(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_rounded(v) for v in value]
    if isinstance(value, np.ndarray):
        return _rounded(value.tolist())
    if isinstance(value, (bool, np.bool_)) or value is None or isinstance(value, str):
        return value if not isinstance(value, np.bool_) else bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return round(float(value), DECIMALS) + 0.0 if np.isfinite(value) else str(float(value))
    return str(value)


def scene_fingerprint(sim_state: np.ndarray, drawn: dict) -> str:
    """(S,) float64 physics state + the episode's drawn parameters -> 16 hex."""
    state = np.round(np.asarray(sim_state, dtype=np.float64), DECIMALS) + 0.0
    doc = json.dumps({"state": state.tolist(), "drawn": _rounded(drawn)}, sort_keys=True)
    return hashlib.blake2b(doc.encode(), digest_size=8).hexdigest()


class ActionDigest:
    """Running digest of the executed actions ((7,) float32 each)."""

    def __init__(self):
        self._h = hashlib.blake2b(digest_size=8)

    def update(self, action: np.ndarray) -> None:
        self._h.update(np.asarray(action, dtype=np.float32).tobytes())

    def hexdigest(self) -> str:
        return self._h.hexdigest()
