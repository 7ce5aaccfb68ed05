"""fm_dit: conditional flow matching from Gaussian noise on the raw (normalised) action chunk, with
a DiT over action tokens; 10 Euler steps."""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from robustbench_sf.policies.nn.dit import DiT
from robustbench_sf.policies.nn.encoders import ObsEncoder
from robustbench_sf.policies.torch_policy import TorchPolicy, TorchPolicyConfig, randn
from robustbench_sf.registry import POLICIES


@dataclass(frozen=True)
class DiTConfig(TorchPolicyConfig):
    dit_dim: int = 256
    dit_depth: int = 4
    dit_heads: int = 4
    steps: int = 10
    """Euler steps (fm_dit) or diffusion steps (ddpm_dit)."""


class FlowDiTModel(nn.Module):
    def __init__(self, c: DiTConfig):
        super().__init__()
        self.c = c
        self.inference_steps = c.steps
        self.obs = ObsEncoder(c.n_obs_steps, c.encoder, c.feat_dim, cond_dim=c.cond_dim, pool=c.pool)
        self.net = DiT(c.horizon, cond_dim=c.cond_dim, dim=c.dit_dim, depth=c.dit_depth, heads=c.dit_heads)

    def loss(self, batch):
        cond = self.obs(batch["images"], batch["states"])
        x1 = batch["future"]
        x0 = torch.randn_like(x1)
        t = torch.rand(x1.shape[0], device=x1.device)
        xt = (1 - t[:, None, None]) * x0 + t[:, None, None] * x1
        loss = F.mse_loss(self.net(xt, t, cond), x1 - x0)
        return loss, {"flow": loss.item()}

    def sample(self, batch, generator=None):
        cond = self.obs(batch["images"], batch["states"])
        x = randn((cond.shape[0], self.c.horizon, 7), generator, cond)
        n = self.c.steps
        for k in range(n):
            t = torch.full((x.shape[0],), k / n, device=x.device)
            x = x + self.net(x, t, cond) / n
        return x


@POLICIES.register("fm_dit")
class FlowDiTPolicy(TorchPolicy):
    name = "fm_dit"
    config_cls = DiTConfig

    def build_model(self):
        return FlowDiTModel(self.config)


@POLICIES.register("fm_dit_blind")
class FlowDiTBlindPolicy(FlowDiTPolicy):
    """Vision-necessity control for FM-DiT: trained and evaluated on constant grey images, nothing
    else changed (the `make demo` control: FM-DiT trains in minutes on one core)."""

    name = "fm_dit_blind"
    pinned_config = {"blind": True}
    control = True
