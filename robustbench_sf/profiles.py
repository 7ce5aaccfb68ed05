"""Budget profiles: same code path, different numbers. ``test`` runs in seconds (CI), ``quick`` on a
CPU laptop, ``paper`` is the paper's scale (448 px, ResNet18, 100 epochs, 99 demos: a GPU job)."""
from __future__ import annotations

from dataclasses import dataclass, field

from robustbench_sf.errors import SfbenchError


@dataclass(frozen=True)
class Profile:
    name: str
    image_size: int
    """Camera side (pixels) for demos, training and evaluation."""
    n_demos: int
    epochs: int
    n_obs_steps: int
    encoder: str
    batch_size: int = 32
    warmup_steps: int = 500
    eval_episodes: int = 50
    eval_seeds: tuple[int, ...] = (42, 43, 44)
    task_demos: dict = field(default_factory=dict)
    """Task -> demo count where a task needs another than ``n_demos`` (data, not code: the core
    knows no task). quick: pick_cube 100, where 50 starve every method (A2A 83 -> 98 %, VITA
    23 -> 98 %, FM-DiT 8 -> 37 % with 100, docs/results/pick_cube_sighted_ceiling.md)."""
    model: dict = field(default_factory=dict)
    """Policy config overrides (applied to the fields a policy's config has): network widths;
    quick sets SlotFlow's ``anchor_gain`` to 100: the zero-initialised anchor scale moves about
    lr per Adam step, so in quick's ~1.5k steps at gain 1 it stays near 0 (measured: |scale| 0.01-0.02,
    a semantic-only policy in effect); at gain 100 it reached an effective 0.24 and SlotFlow then
    beat A2A under ``pos`` by 20 points on the +-8 cm demos (previous close_box study)."""

    def demos_for(self, task: str) -> int:
        """Expert demonstrations this profile trains ``task``'s policies on."""
        return int(self.task_demos.get(task, self.n_demos))

    def policy_overrides(self, policy_cls) -> dict:
        """The config fields this profile sets for ``policy_cls`` (only those its config has)."""
        fields = set(policy_cls.config_cls.__dataclass_fields__) - set(getattr(policy_cls, "pinned_config", {}))
        wanted = {**self.model, "n_obs_steps": self.n_obs_steps, "encoder": self.encoder}
        return {k: v for k, v in wanted.items() if k in fields}


PROFILES = {p.name: p for p in [
    Profile("test", image_size=32, n_demos=3, epochs=2, n_obs_steps=2, encoder="cnn", batch_size=16,
            warmup_steps=5, eval_episodes=2, eval_seeds=(42,),
            model={"feat_dim": 16, "cond_dim": 64, "latent_dim": 64, "dit_dim": 32, "dit_depth": 2,
                   "unet_dims": (32, 64), "slot_dim": 32, "cfm_width": 32,
                   "decoder_hidden": 16}),
    Profile("quick", image_size=84, n_demos=50, epochs=10, n_obs_steps=2, encoder="cnn", warmup_steps=200,
            eval_episodes=20, eval_seeds=(42, 43, 44), task_demos={"pick_cube": 100},
            model={"cfm_input": 64, "anchor_gain": 100.0}),
    Profile("paper", image_size=448, n_demos=99, epochs=100, n_obs_steps=8, encoder="resnet18",
            eval_episodes=50, model={"cfm_input": 224, "backbone": "resnet18"}),
]}


def get_profile(name: str) -> Profile:
    if name not in PROFILES:
        raise SfbenchError(f"unknown profile '{name}'; valid: {', '.join(PROFILES)}")
    return PROFILES[name]
