"""score_unet: score-based VP-SDE (Song et al. 2021) with the 1D temporal conditional U-Net of
Diffusion Policy (FiLM); the net predicts the clean chunk x0 (or the noise), which gives the
score -(x_t - mean x0) / std^2; 100 reverse-SDE
Euler-Maruyama steps from t = 1 to t = eps, the last one noise-free, with the x0 estimate clipped
to [-1, 1] at every step."""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from robustbench_sf.policies.nn.encoders import ObsEncoder
from robustbench_sf.policies.nn.schedules import VPSDE
from robustbench_sf.policies.nn.unet1d import ConditionalUnet1D
from robustbench_sf.policies.torch_policy import TorchPolicy, TorchPolicyConfig, randn
from robustbench_sf.registry import POLICIES


@dataclass(frozen=True)
class ScoreUnetConfig(TorchPolicyConfig):
    unet_dims: tuple[int, ...] = (128, 256)
    steps: int = 100
    beta_min: float = 0.1
    beta_max: float = 20.0
    prediction: str = "x0"
    """What the U-Net outputs: 'x0' (the clean chunk; learns much faster with the small U-Net) or
    'eps' (the noise). Either gives the score: -(x_t - mean x0) / std^2 = -eps / std."""


class ScoreUnetModel(nn.Module):
    def __init__(self, c: ScoreUnetConfig):
        super().__init__()
        self.c = c
        self.inference_steps = c.steps
        self.sde = VPSDE(c.beta_min, c.beta_max)
        self.obs = ObsEncoder(c.n_obs_steps, c.encoder, c.feat_dim, cond_dim=c.cond_dim, pool=c.pool)
        self.net = ConditionalUnet1D(cond_dim=c.cond_dim, dims=tuple(c.unet_dims))

    def loss(self, batch):
        cond = self.obs(batch["images"], batch["states"])
        x0 = batch["future"]
        t = torch.rand(x0.shape[0], device=x0.device) * (1 - self.sde.eps) + self.sde.eps
        mean, std = self.sde.marginal(t)
        eps = torch.randn_like(x0)
        xt = mean[:, None, None] * x0 + std[:, None, None] * eps
        target = x0 if self.c.prediction == "x0" else eps
        loss = F.mse_loss(self.net(xt, t, cond), target)
        return loss, {self.c.prediction: loss.item()}

    def sample(self, batch, generator=None):
        cond = self.obs(batch["images"], batch["states"])
        shape = (cond.shape[0], self.c.horizon, 7)
        x = randn(shape, generator, cond)
        ts = torch.linspace(1.0, self.sde.eps, self.c.steps + 1, device=x.device)
        for i in range(self.c.steps):
            t, dt = ts[i], ts[i + 1] - ts[i]  # dt < 0
            tb = t.expand(x.shape[0])
            mean, std = (v[:, None, None] for v in self.sde.marginal(tb))
            # predicted x0 clipped to the normalised action range, the noise re-derived from it
            # (the x0 clipping of Diffusion Policy's DDPM sampler, applied to the VP-SDE)
            out = self.net(x, tb, cond)
            x0 = (out if self.c.prediction == "x0" else (x - std * out) / mean).clamp(-1, 1)
            score = -(x - mean * x0) / std ** 2
            beta = self.sde.beta(t)
            drift = -0.5 * beta * x - beta * score
            x = x + drift * dt
            if i < self.c.steps - 1:
                x = x + torch.sqrt(beta * -dt) * randn(shape, generator, cond)
        return x


@POLICIES.register("score_unet")
class ScoreUnetPolicy(TorchPolicy):
    name = "score_unet"
    config_cls = ScoreUnetConfig

    def build_model(self):
        return ScoreUnetModel(self.config)
