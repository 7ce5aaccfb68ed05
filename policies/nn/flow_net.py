"""SimpleFlowNet (A2A paper A.2): velocity field over 512-d latents, conditioned by addition.

time tau (B,) -> sinusoidal(256) -> Linear 1024 -> Mish -> Linear 512; condition Linear 512->512
ADDED to it; 4 residual blocks, each LayerNorm (no affine) modulated by (1 + scale) and shift,
MLP 512 -> 2048 -> 512, times gamma, with (gamma, scale, shift) from a zero-initialised Linear of
SiLU(t + c); final LayerNorm + Linear.
"""
from __future__ import annotations

import math

import torch
from torch import nn


def sinusoidal(t: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    """(B,) times -> (B, dim) sin/cos features (frequencies log-spaced from 1 to 1/max_period)."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, device=t.device, dtype=torch.float32) / half)
    args = t.float()[:, None] * freqs[None]
    return torch.cat([torch.sin(args), torch.cos(args)], dim=-1)


class TimeEmbedding(nn.Module):
    def __init__(self, dim: int, sin_dim: int = 256, scale: float = 1000.0):
        super().__init__()
        self.sin_dim, self.scale = sin_dim, scale
        self.mlp = nn.Sequential(nn.Linear(sin_dim, 2 * dim), nn.Mish(), nn.Linear(2 * dim, dim))

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        """t in [0, 1] (flow time) or step index; scaled by ``scale`` before the sinusoids."""
        return self.mlp(sinusoidal(t * self.scale, self.sin_dim))


class ModulatedBlock(nn.Module):
    def __init__(self, dim: int, hidden: int):
        super().__init__()
        self.norm = nn.LayerNorm(dim, elementwise_affine=False)
        self.mlp = nn.Sequential(nn.Linear(dim, hidden), nn.GELU(), nn.Linear(hidden, dim))
        self.mod = nn.Sequential(nn.SiLU(), nn.Linear(dim, 3 * dim))
        nn.init.zeros_(self.mod[1].weight)
        nn.init.zeros_(self.mod[1].bias)

    def forward(self, x: torch.Tensor, emb: torch.Tensor) -> torch.Tensor:
        gamma, scale, shift = self.mod(emb).chunk(3, dim=-1)
        return x + gamma * self.mlp(self.norm(x) * (1 + scale) + shift)


class SimpleFlowNet(nn.Module):
    """v(z, tau, c): (B, dim), (B,), (B, cond_dim) -> (B, dim)."""

    def __init__(self, dim: int = 512, cond_dim: int = 512, depth: int = 4, hidden: int = 2048):
        super().__init__()
        self.time = TimeEmbedding(dim)
        self.cond = nn.Linear(cond_dim, dim)
        self.inp = nn.Linear(dim, dim)
        self.blocks = nn.ModuleList(ModulatedBlock(dim, hidden) for _ in range(depth))
        self.out = nn.Sequential(nn.LayerNorm(dim), nn.Linear(dim, dim))

    def forward(self, z: torch.Tensor, tau: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        emb = self.time(tau) + self.cond(cond)
        x = self.inp(z)
        for block in self.blocks:
            x = block(x, emb)
        return self.out(x)
