"""Seed derivation. An episode's draws depend only on its key, never on run order or worker count."""
from __future__ import annotations

import hashlib

import numpy as np


def key_entropy(*parts: object) -> int:
    """A stable 128-bit integer from the string form of ``parts`` (independent of PYTHONHASHSEED)."""
    text = "\x1f".join(str(p) for p in parts)
    return int.from_bytes(hashlib.blake2b(text.encode(), digest_size=16).digest(), "little")


def episode_rng(seed: int, task: str, condition: str, index: int, stream: str = "scene") -> np.random.Generator:
    """Generator for one episode's ``stream`` ("scene" for the task and perturbations, "policy" for sampling)."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), key_entropy(task, condition, int(index), stream)]))
