"""Budget profiles: same code path, different numbers. ``test`` runs in seconds (CI), ``quick`` on a
CPU laptop, ``paper`` is the paper's scale (448 px, 100 epochs, 99 demos: a GPU job). What a profile
sets for one policy's network (widths, backbone) belongs to the protocol (``Protocol.overrides``)."""
from __future__ import annotations

from dataclasses import dataclass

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

    def demos_for(self, task: str) -> int:
        """Expert demonstrations this profile trains ``task``'s policies on (the current
        protocol's ``task_demos`` where it names the task)."""
        from robustbench_sf.protocol.definition import current

        return int(current().task_demos.get(self.name, {}).get(task, self.n_demos))

    def demo_condition_for(self, task: str) -> str | None:
        """The condition this profile records ``task``'s demos under (the current protocol's
        ``demo_conditions``), or None: demos are never perturbed by default."""
        from robustbench_sf.protocol.definition import current

        return current().demo_conditions.get(self.name, {}).get(task)

    def epochs_for(self, policy: str) -> int:
        """Epochs this profile trains ``policy`` for (the current protocol's ``policy_epochs``
        where it names the policy, else the profile's ``epochs``)."""
        from robustbench_sf.protocol.definition import current

        return int(current().policy_epochs.get(self.name, {}).get(policy, self.epochs))

    def policy_overrides(self, policy_cls, name: str | None = None) -> dict:
        """The config fields this profile sets for ``policy_cls`` (registered as ``name``, default
        its class ``name``): ``n_obs_steps`` and ``encoder`` where its config has them, then the
        current protocol's per-policy overrides, which must all be fields of its config."""
        from robustbench_sf.protocol.definition import current

        fields = set(policy_cls.config_cls.__dataclass_fields__) - set(getattr(policy_cls, "pinned_config", {}))
        generic = {k: v for k, v in {"n_obs_steps": self.n_obs_steps, "encoder": self.encoder}.items() if k in fields}
        from robustbench_sf.util.config_check import check_values

        proto, policy = current(), name or policy_cls.name
        wanted = check_values(policy_cls.config_cls, proto.policy_overrides(self.name, policy, fields),
                              f"protocol {proto.name!r} [overrides.{self.name}.{policy}]")
        return {**generic, **wanted}


PROFILES = {p.name: p for p in [
    Profile("test", image_size=32, n_demos=3, epochs=2, n_obs_steps=2, encoder="cnn", batch_size=16,
            warmup_steps=5, eval_episodes=2, eval_seeds=(42,)),
    Profile("quick", image_size=84, n_demos=50, epochs=10, n_obs_steps=2, encoder="cnn", warmup_steps=200,
            eval_episodes=20, eval_seeds=(42, 43, 44)),
    Profile("paper", image_size=448, n_demos=99, epochs=100, n_obs_steps=8, encoder="resnet18",
            eval_episodes=50),
]}


def get_profile(name: str) -> Profile:
    if name not in PROFILES:
        raise SfbenchError(f"unknown profile '{name}'; valid: {', '.join(PROFILES)}")
    return PROFILES[name]
