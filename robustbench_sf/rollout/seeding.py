"""Seed derivation. An episode's draws depend only on its key, never on run order or worker count.

Streams of one episode (rollout seed s, task, condition c, episode index i):
    scene            (s, task, purpose, i)         task placement + jitter
    perturbation p   (s, task, i, p)               each perturbation's own draws (a condition names
                                                   a perturbation at most once)
    policy           (s, task, i, "policy")        a policy's sampling noise

None of them depends on the condition: common random numbers. The same policy on the same scene
draws the same noise under every condition, and two conditions that share a perturbation draw the
same numbers for it (a translation of 3 cm and one of 6 cm push the same way), so what differs
between a policy's level0 and level2 episode of one key is only what level2 perturbs. A policy that
never sees the image then scores the same under a visual-only condition as at level 0, episode by
episode (``sfbench report`` checks it).
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np


def key_entropy(*parts: object) -> int:
    """A stable 128-bit integer from the string form of ``parts`` (independent of PYTHONHASHSEED)."""
    text = "\x1f".join(str(p) for p in parts)
    return int.from_bytes(hashlib.blake2b(text.encode(), digest_size=16).digest(), "little")


def keyed_rng(seed: int, *parts: object) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), key_entropy(*parts)]))


@dataclass(frozen=True)
class EpisodeStreams:
    """The random streams of one episode key (see module docstring)."""

    seed: int
    task: str
    condition: str
    index: int
    purpose: str = "eval"
    """'eval' for rollouts, 'demos' for demonstrations (keeps demo scenes apart from eval scenes)."""

    def scene(self) -> np.random.Generator:
        return keyed_rng(self.seed, self.task, self.purpose, int(self.index), "scene")

    def perturbation(self, name: str) -> np.random.Generator:
        return keyed_rng(self.seed, self.task, self.purpose, int(self.index), "perturbation", name)

    def policy(self) -> np.random.Generator:
        return keyed_rng(self.seed, self.task, self.purpose, int(self.index), "policy")
