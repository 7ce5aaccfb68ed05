"""Iterative slot attention (Locatello et al. 2020) over backbone tokens.

    SlotAttention(tokens (B, N, C)) -> slots (B, K, D), attn (B, K, N)
attn is softmax over the K slots (each token's soft assignment, sums to 1 over slots); slot updates
use it renormalised over tokens (a weighted mean), then a GRU and a residual MLP. Initial slots are
K learned vectors (deterministic, so inference needs no noise); which slot is the foreground is
decided by the data (``cfm.py`` counts which slot's attention mass lies inside the target mask).
"""
from __future__ import annotations

import torch
from torch import nn


class SlotAttention(nn.Module):
    def __init__(self, in_dim: int, dim: int = 256, n_slots: int = 2, iters: int = 3, hidden: int = 512):
        super().__init__()
        self.n_slots, self.iters, self.dim = n_slots, iters, dim
        self.scale = dim ** -0.5
        self.slots_init = nn.Parameter(torch.randn(n_slots, dim) * dim ** -0.5)
        self.norm_in = nn.LayerNorm(in_dim)
        self.to_k = nn.Linear(in_dim, dim, bias=False)
        self.to_v = nn.Linear(in_dim, dim, bias=False)
        self.to_q = nn.Linear(dim, dim, bias=False)
        self.norm_slots = nn.LayerNorm(dim)
        self.norm_mlp = nn.LayerNorm(dim)
        self.gru = nn.GRUCell(dim, dim)
        self.mlp = nn.Sequential(nn.Linear(dim, hidden), nn.ReLU(inplace=True), nn.Linear(hidden, dim))

    def forward(self, tokens: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        b = tokens.shape[0]
        x = self.norm_in(tokens)
        k, v = self.to_k(x), self.to_v(x)
        slots = self.slots_init.expand(b, -1, -1)
        for _ in range(self.iters):
            prev = slots
            q = self.to_q(self.norm_slots(slots))
            attn = torch.softmax(torch.einsum("bkd,bnd->bkn", q, k) * self.scale, dim=1)
            weights = attn / (attn.sum(dim=-1, keepdim=True) + 1e-8)
            updates = torch.einsum("bkn,bnd->bkd", weights, v)
            slots = self.gru(updates.reshape(-1, self.dim), prev.reshape(-1, self.dim)).view(b, -1, self.dim)
            slots = slots + self.mlp(self.norm_mlp(slots))
        return slots, attn
