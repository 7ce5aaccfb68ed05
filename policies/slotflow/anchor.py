"""Spatial anchor: a normalised image point (B, 2) in [0, 1] -> (B, out_dim) condition.

Multi-frequency sinusoids sin/cos(2 pi f p) at ``n_freqs`` log-spaced frequencies from 1 to
``max_freq`` cycles per image (kept below the Nyquist limit of the token grid: higher ones alias),
a Linear, and a learnable scalar scale initialised to 0, so that at initialisation the spatial
branch contributes exactly nothing and the policy starts as its semantic-only self.
"""
from __future__ import annotations

import math

import torch
from torch import nn


class SpatialAnchor(nn.Module):
    def __init__(self, out_dim: int = 512, n_freqs: int = 8, max_freq: float = 16.0, gain: float = 1.0):
        super().__init__()
        self.gain = gain  # effective scale = gain * scale: under Adam the scale moves ~lr per step, gain x faster
        freqs = torch.logspace(0, math.log10(max_freq), n_freqs)
        self.register_buffer("freqs", freqs, persistent=False)
        self.proj = nn.Linear(4 * n_freqs, out_dim)
        self.scale = nn.Parameter(torch.zeros(()))

    def encode(self, p: torch.Tensor) -> torch.Tensor:
        """(B, 2) -> (B, 4 n_freqs) sinusoids."""
        ang = 2 * math.pi * p[:, :, None] * self.freqs
        return torch.cat([ang.sin(), ang.cos()], dim=-1).flatten(1)

    def forward(self, p: torch.Tensor) -> torch.Tensor:
        return (self.gain * self.scale) * self.proj(self.encode(p))
