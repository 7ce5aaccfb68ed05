"""ddpm_dit: DDPM (100 steps, epsilon prediction, squared-cosine schedule) with the fm_dit DiT."""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from robustbench_sf.policies.fm_dit import DiTConfig
from robustbench_sf.policies.nn.dit import DiT
from robustbench_sf.policies.nn.encoders import ObsEncoder
from robustbench_sf.policies.nn.schedules import DDPMSchedule
from robustbench_sf.policies.torch_policy import TorchPolicy, randn
from robustbench_sf.registry import POLICIES


@dataclass(frozen=True)
class DDPMConfig(DiTConfig):
    steps: int = 100


class DDPMDiTModel(nn.Module):
    def __init__(self, c: DDPMConfig):
        super().__init__()
        self.c = c
        self.inference_steps = c.steps
        self.schedule = DDPMSchedule(c.steps)
        self.obs = ObsEncoder(c.n_obs_steps, c.encoder, c.feat_dim, cond_dim=c.cond_dim, pool=c.pool)
        # time input is the step index / steps, so the embedding sees [0, 1) like the flow models
        self.net = DiT(c.horizon, cond_dim=c.cond_dim, dim=c.dit_dim, depth=c.dit_depth, heads=c.dit_heads)

    def loss(self, batch):
        cond = self.obs(batch["images"], batch["states"])
        x0 = batch["future"]
        eps = torch.randn_like(x0)
        k = torch.randint(0, self.c.steps, (x0.shape[0],), device=x0.device)
        xk = self.schedule.add_noise(x0, eps, k)
        loss = F.mse_loss(self.net(xk, k.float() / self.c.steps, cond), eps)
        return loss, {"eps": loss.item()}

    def sample(self, batch, generator=None):
        cond = self.obs(batch["images"], batch["states"])
        shape = (cond.shape[0], self.c.horizon, 7)
        x = randn(shape, generator, cond)
        for k in reversed(range(self.c.steps)):
            t = torch.full((x.shape[0],), k / self.c.steps, device=x.device)
            x = self.schedule.step(x, self.net(x, t, cond), k, randn(shape, generator, cond))
        return x


@POLICIES.register("ddpm_dit")
class DDPMDiTPolicy(TorchPolicy):
    name = "ddpm_dit"
    config_cls = DDPMConfig

    def build_model(self):
        return DDPMDiTModel(self.config)
