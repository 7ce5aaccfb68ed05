"""vita: vision-to-action flow (arXiv 2507.13231). The flow starts from the projected visual latent
(no separate condition), then the same action autoencoder, losses and 6 Euler steps as a2a."""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from robustbench_sf.policies.a2a import A2AConfig, LatentFlowModel
from robustbench_sf.policies.torch_policy import TorchPolicy
from robustbench_sf.registry import POLICIES


@dataclass(frozen=True)
class VitaConfig(A2AConfig):
    pass


class VitaModel(LatentFlowModel):
    def __init__(self, c: VitaConfig):
        super().__init__(c)
        self.to_latent = nn.Linear(c.cond_dim, c.latent_dim)

    def start_and_cond(self, batch, generator=None):
        z0 = self.to_latent(self.obs(batch["images"], batch["states"]))
        return z0, torch.zeros(z0.shape[0], self.c.cond_dim, device=z0.device)


@POLICIES.register("vita")
class VitaPolicy(TorchPolicy):
    name = "vita"
    config_cls = VitaConfig

    def build_model(self):
        return VitaModel(self.config)
