"""Action-sequence codecs: the 1D-CNN sequence encoder (history encoder and chunk encoder of A2A)
and the MLP chunk decoder. Sequences are (B, T, D_a), normalised to [-1, 1]."""
from __future__ import annotations

import math

import torch
from torch import nn


class SequenceEncoder(nn.Module):
    """(B, T, D_a) -> (B, latent): Conv1d k=5 s=2 blocks (width ``channels``, ReLU) until length 1,
    then Linear. With T = 8 that is 3 blocks (8 -> 4 -> 2 -> 1), as in A2A."""

    def __init__(self, length: int, action_dim: int = 7, channels: int = 512, latent: int = 512):
        super().__init__()
        blocks, c = [], action_dim
        for _ in range(max(1, math.ceil(math.log2(length)))):
            blocks += [nn.Conv1d(c, channels, 5, stride=2, padding=2), nn.ReLU(inplace=True)]
            c = channels
        self.conv = nn.Sequential(*blocks)
        self.proj = nn.Linear(channels, latent)

    def forward(self, seq: torch.Tensor) -> torch.Tensor:
        h = self.conv(seq.transpose(1, 2))  # (B, C, L')
        return self.proj(h.mean(dim=-1))


class ChunkDecoder(nn.Module):
    """(B, latent) -> (B, T_p, D_a): Linear, 4 residual GELU MLP blocks, Linear."""

    def __init__(self, horizon: int, action_dim: int = 7, latent: int = 512, depth: int = 4):
        super().__init__()
        self.horizon, self.action_dim = horizon, action_dim
        self.inp = nn.Linear(latent, latent)
        self.blocks = nn.ModuleList(
            nn.Sequential(nn.LayerNorm(latent), nn.Linear(latent, latent), nn.GELU(), nn.Linear(latent, latent))
            for _ in range(depth))
        self.out = nn.Linear(latent, horizon * action_dim)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        x = self.inp(z)
        for block in self.blocks:
            x = x + block(x)
        return self.out(x).view(-1, self.horizon, self.action_dim)
