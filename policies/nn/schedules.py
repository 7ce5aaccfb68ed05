"""Noise schedules: DDPM (squared-cosine betas, epsilon prediction) and the VP-SDE (Song et al.)."""
from __future__ import annotations

import math

import torch


class DDPMSchedule:
    """Discrete DDPM with ``steps`` steps and the squared-cosine beta schedule (Nichol & Dhariwal)."""

    def __init__(self, steps: int = 100, max_beta: float = 0.999):
        f = lambda t: math.cos((t + 0.008) / 1.008 * math.pi / 2) ** 2  # noqa: E731
        betas = [min(1 - f((i + 1) / steps) / f(i / steps), max_beta) for i in range(steps)]
        self.steps = steps
        self.betas = torch.tensor(betas, dtype=torch.float32)
        self.alphas = 1.0 - self.betas
        self.alpha_bar = torch.cumprod(self.alphas, dim=0)

    def add_noise(self, x0, eps, k):
        """x_k = sqrt(abar_k) x0 + sqrt(1 - abar_k) eps; k (B,) integer steps."""
        ab = self.alpha_bar.to(x0.device)[k].view(-1, *([1] * (x0.dim() - 1)))
        return ab.sqrt() * x0 + (1 - ab).sqrt() * eps

    def step(self, x, eps_hat, k: int, noise):
        """One reverse step k -> k-1 (x0 clipped to [-1, 1], posterior variance beta-tilde)."""
        ab = self.alpha_bar[k]
        ab_prev = self.alpha_bar[k - 1] if k > 0 else torch.tensor(1.0)
        x0 = ((x - (1 - ab).sqrt() * eps_hat) / ab.sqrt()).clamp(-1, 1)
        beta = self.betas[k]
        mean = (ab_prev.sqrt() * beta / (1 - ab)) * x0 + (self.alphas[k].sqrt() * (1 - ab_prev) / (1 - ab)) * x
        if k == 0:
            return mean
        var = beta * (1 - ab_prev) / (1 - ab)
        return mean + var.sqrt() * noise


class VPSDE:
    """dx = -1/2 beta(t) x dt + sqrt(beta(t)) dW, beta(t) = beta_min + t (beta_max - beta_min), t in [0, 1]."""

    def __init__(self, beta_min: float = 0.1, beta_max: float = 20.0, eps: float = 1e-3):
        self.beta_min, self.beta_max, self.eps = beta_min, beta_max, eps

    def beta(self, t):
        return self.beta_min + t * (self.beta_max - self.beta_min)

    def marginal(self, t):
        """(mean coefficient, std) of x_t given x_0."""
        log_mean = -0.25 * t ** 2 * (self.beta_max - self.beta_min) - 0.5 * t * self.beta_min
        mean = torch.exp(log_mean)
        return mean, torch.sqrt(1.0 - mean ** 2)
