"""Episode mechanics shared by every rollout: perturbation hooks around reset and each step.

Order within an episode:
    on_model (each perturbation) -> task reset (placement + jitter, scene stream) ->
    on_reset (each) -> control steps, each preceded by every on_step(t) -> undo (reverse order).
Each perturbation draws from its own stream (``EpisodeStreams.perturbation(name)``).
"""
from __future__ import annotations

from typing import Sequence

from robustbench_sf.seeding import EpisodeStreams


class PerturbedEpisode:
    """One episode's perturbation bookkeeping on ``env``; ``params`` collects everything drawn."""

    def __init__(self, env, streams: EpisodeStreams, perturbations: Sequence):
        self.env, self.streams = env, streams
        self.perturbations = list(perturbations)
        self.rngs = {p.name: streams.perturbation(p.name) for p in self.perturbations}
        self.params: dict = {}

    def start(self, privileged: bool = False) -> dict:
        """Model hooks, reset, reset hooks. Returns the first observation."""
        for p in self.perturbations:
            self.params[p.name] = {"model": p.on_model(self.env, self.rngs[p.name])}
        self.env.reset(self.streams.scene())
        self.params["scene"] = self.env.scene_params
        for p in self.perturbations:
            self.params[p.name]["reset"] = p.on_reset(self.env, self.rngs[p.name])
        return self.env.observe(privileged=privileged)

    def before_step(self, t: int) -> bool:
        """Run every on_step(t) hook and record what it drew. True if any changed something."""
        changed = False
        for p in self.perturbations:
            drawn = p.on_step(self.env, t, self.rngs[p.name])
            if drawn:
                self.params[p.name].setdefault("steps", []).append(drawn)
                changed = True
        return changed

    def end(self) -> None:
        for p in reversed(self.perturbations):
            p.undo(self.env)
