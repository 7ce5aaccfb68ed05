"""Per-dimension min-max normalisation to [-1, 1], fitted on the training set, stored as JSON."""
from __future__ import annotations

import numpy as np
import torch

MIN_RANGE = 1e-3  #: dims that barely vary are scaled as if their range were this (no blow-up)


class MinMaxNormalizer:
    def __init__(self, low: np.ndarray, high: np.ndarray):
        self.low = np.asarray(low, np.float32)
        self.high = np.asarray(high, np.float32)
        span = np.maximum(self.high - self.low, MIN_RANGE)
        self.center = (self.high + self.low) / 2
        self.half = span / 2

    @classmethod
    def fit(cls, data: np.ndarray) -> "MinMaxNormalizer":
        """data (N, D) -> normaliser of its columns."""
        return cls(data.min(axis=0), data.max(axis=0))

    def normalize(self, x):
        if isinstance(x, torch.Tensor):
            return (x - torch.as_tensor(self.center, device=x.device)) / torch.as_tensor(self.half, device=x.device)
        return (x - self.center) / self.half

    def unnormalize(self, x):
        if isinstance(x, torch.Tensor):
            return x * torch.as_tensor(self.half, device=x.device) + torch.as_tensor(self.center, device=x.device)
        return x * self.half + self.center

    def to_json(self) -> dict:
        return {"low": self.low.tolist(), "high": self.high.tolist()}

    @classmethod
    def from_json(cls, d: dict) -> "MinMaxNormalizer":
        return cls(np.array(d["low"]), np.array(d["high"]))
