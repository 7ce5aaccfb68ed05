"""1D temporal conditional U-Net with FiLM conditioning (Diffusion Policy's ConditionalUnet1D)."""
from __future__ import annotations

import torch
from torch import nn

from robustbench_sf.policies.nn.flow_net import TimeEmbedding


class ConvBlock(nn.Sequential):
    def __init__(self, cin: int, cout: int, k: int = 5):
        super().__init__(nn.Conv1d(cin, cout, k, padding=k // 2), nn.GroupNorm(8, cout), nn.Mish())


class FiLMResBlock(nn.Module):
    """Two conv blocks; the condition scales and shifts the first one's output per channel."""

    def __init__(self, cin: int, cout: int, cond_dim: int):
        super().__init__()
        self.b1, self.b2 = ConvBlock(cin, cout), ConvBlock(cout, cout)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * cout))
        self.skip = nn.Conv1d(cin, cout, 1) if cin != cout else nn.Identity()

    def forward(self, x, c):
        scale, bias = self.film(c)[:, :, None].chunk(2, dim=1)
        return self.b2(self.b1(x) * (1 + scale) + bias) + self.skip(x)


class ConditionalUnet1D(nn.Module):
    """x (B, T_p, D_a), t (B,), cond (B, cond_dim) -> (B, T_p, D_a). T_p must be divisible by
    2 ** (len(dims) - 1)."""

    def __init__(self, action_dim: int = 7, cond_dim: int = 512, dims=(128, 256), time_dim: int = 128,
                 time_scale: float = 1000.0):
        super().__init__()
        self.time = TimeEmbedding(time_dim, scale=time_scale)
        c_dim = cond_dim + time_dim
        chans = [action_dim, *dims]
        self.down = nn.ModuleList()
        for i, (a, b) in enumerate(zip(chans[:-1], chans[1:])):
            last = i == len(dims) - 1
            self.down.append(nn.ModuleList([FiLMResBlock(a, b, c_dim), FiLMResBlock(b, b, c_dim),
                                            nn.Identity() if last else nn.Conv1d(b, b, 3, 2, 1)]))
        self.mid = nn.ModuleList([FiLMResBlock(dims[-1], dims[-1], c_dim), FiLMResBlock(dims[-1], dims[-1], c_dim)])
        self.up = nn.ModuleList()
        for a, b in zip(reversed(dims[1:]), reversed(dims[:-1])):
            self.up.append(nn.ModuleList([FiLMResBlock(2 * a, b, c_dim), FiLMResBlock(b, b, c_dim),
                                          nn.ConvTranspose1d(b, b, 4, 2, 1)]))
        self.final = nn.Sequential(ConvBlock(dims[0], dims[0]), nn.Conv1d(dims[0], action_dim, 1))

    def forward(self, x, t, cond):
        c = torch.cat([self.time(t), cond], dim=-1)
        h = x.transpose(1, 2)
        skips = []
        for r1, r2, down in self.down:
            h = r2(r1(h, c), c)
            skips.append(h)
            h = down(h)
        for r in self.mid:
            h = r(h, c)
        for r1, r2, up in self.up:
            h = up(r2(r1(torch.cat([h, skips.pop()], dim=1), c), c))
        return self.final(h).transpose(1, 2)
