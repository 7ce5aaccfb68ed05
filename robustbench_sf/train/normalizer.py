"""Per-dimension min-max normalisation to [-1, 1], fitted on the training set, stored as JSON.

A dimension that (nearly) never varies in the training set (its range is below ``MIN_RANGE``, e.g.
the rotation of a pointing-down gripper, or a gripper that stays closed) normalises to 0 and
unnormalises to its constant: a value outside the training range cannot blow up to thousands.
"""
from __future__ import annotations

import numpy as np
import torch

MIN_RANGE = 1e-3  #: dims whose training range is below this are treated as constant


class MinMaxNormalizer:
    def __init__(self, low: np.ndarray, high: np.ndarray):
        self.low = np.asarray(low, np.float32)
        self.high = np.asarray(high, np.float32)
        span = self.high - self.low
        varies = span >= MIN_RANGE
        self.center = ((self.high + self.low) / 2).astype(np.float32)
        self.half = np.where(varies, span / 2, 0.0).astype(np.float32)
        """Unnormalise scale per dim (0 for constant dims)."""
        self.scale = np.where(varies, 2.0 / np.where(varies, span, 1.0), 0.0).astype(np.float32)
        """Normalise scale per dim (0 for constant dims)."""

    @classmethod
    def fit(cls, data: np.ndarray) -> "MinMaxNormalizer":
        """data (N, D) -> normaliser of its columns."""
        return cls(data.min(axis=0), data.max(axis=0))

    def normalize(self, x):
        if isinstance(x, torch.Tensor):
            return (x - torch.as_tensor(self.center, device=x.device)) * torch.as_tensor(self.scale, device=x.device)
        return (x - self.center) * self.scale

    def unnormalize(self, x):
        if isinstance(x, torch.Tensor):
            return x * torch.as_tensor(self.half, device=x.device) + torch.as_tensor(self.center, device=x.device)
        return x * self.half + self.center

    def to_json(self) -> dict:
        return {"low": self.low.tolist(), "high": self.high.tolist()}

    @classmethod
    def from_json(cls, d: dict) -> "MinMaxNormalizer":
        return cls(np.array(d["low"]), np.array(d["high"]))
