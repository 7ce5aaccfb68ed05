"""Spatial Broadcast Decoder for the foreground mask.

    MaskDecoder(slot (B, D), tokens (B, C, h, w)) -> mask logits (B, h, w)
The slot is broadcast over the token grid and concatenated with a 2D coordinate grid in [-1, 1]
and (projected) backbone tokens, then Conv3x3 -> GELU -> Conv3x3 -> GELU -> Conv1x1 (the
reference head, with narrower widths for CPU speed).
"""
from __future__ import annotations

import torch
from torch import nn


def coord_grid(h: int, w: int, like: torch.Tensor) -> torch.Tensor:
    """(1, 2, h, w): x then y, pixel centres in [-1, 1]."""
    ys = (torch.arange(h, device=like.device, dtype=like.dtype) + 0.5) / h * 2 - 1
    xs = (torch.arange(w, device=like.device, dtype=like.dtype) + 0.5) / w * 2 - 1
    gy, gx = torch.meshgrid(ys, xs, indexing="ij")
    return torch.stack([gx, gy])[None]


class MaskDecoder(nn.Module):
    def __init__(self, slot_dim: int, token_dim: int, hidden: int = 64):
        super().__init__()
        self.slot_proj = nn.Linear(slot_dim, hidden)
        self.token_proj = nn.Conv2d(token_dim, hidden, 1)
        self.net = nn.Sequential(nn.Conv2d(2 * hidden + 2, hidden, 3, padding=1), nn.GELU(),
                                 nn.Conv2d(hidden, hidden // 2, 3, padding=1), nn.GELU(),
                                 nn.Conv2d(hidden // 2, 1, 1))

    def forward(self, slot: torch.Tensor, tokens: torch.Tensor) -> torch.Tensor:
        b, _, h, w = tokens.shape
        s = self.slot_proj(slot)[:, :, None, None].expand(-1, -1, h, w)
        grid = coord_grid(h, w, tokens).expand(b, -1, -1, -1)
        return self.net(torch.cat([s, self.token_proj(tokens), grid], dim=1))[:, 0]
