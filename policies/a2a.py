"""a2a: Action-to-Action flow matching (arXiv 2602.07322).

The flow starts from the encoded executed-action history z_his = E_a(A_past) and transports it to
the chunk latent z_1 = enc(A_future) in 6 Euler steps, conditioned on image + state features;
dec(z) decodes a chunk. Losses: flow MSE (x1), 6-step consistency MSE with gradients through every
step (x1), L1 reconstruction of dec(z_hat) and dec(z_1) (x0.5 each).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from robustbench_sf.policies.nn.action_codec import ChunkDecoder, SequenceEncoder
from robustbench_sf.policies.nn.encoders import ObsEncoder
from robustbench_sf.policies.nn.flow_net import SimpleFlowNet
from robustbench_sf.policies.torch_policy import TorchPolicy, TorchPolicyConfig, randn
from robustbench_sf.registry import POLICIES

START_MODES = ("history", "gaussian", "gaussian_scaled", "zero", "shuffle")


@dataclass(frozen=True)
class A2AConfig(TorchPolicyConfig):
    latent_dim: int = 512
    flow_steps: int = 6
    """Euler steps tau_k = k / flow_steps at inference (and in the consistency loss)."""
    start_mode: str = "history"
    """Flow start point: history (A2A), gaussian, gaussian_scaled (noise x RMS of z_his), zero,
    shuffle (z_his of another sample in the batch; at inference with batch 1: a time-reversed history)."""
    w_flow: float = 1.0
    w_cons: float = 1.0
    w_rec: float = 0.5


class LatentFlowModel(nn.Module):
    """Shared by a2a and vita: action autoencoder + SimpleFlowNet between latents."""

    def __init__(self, c: A2AConfig):
        super().__init__()
        if c.start_mode not in START_MODES:
            raise ValueError(f"start_mode must be one of {START_MODES}, got {c.start_mode!r}")
        self.c = c
        self.inference_steps = c.flow_steps
        self.obs = self.build_obs(c)
        self.chunk_enc = SequenceEncoder(c.horizon, channels=c.latent_dim, latent=c.latent_dim)
        self.chunk_dec = ChunkDecoder(c.horizon, latent=c.latent_dim)
        self.flow = SimpleFlowNet(c.latent_dim, c.cond_dim, hidden=4 * c.latent_dim)

    def build_obs(self, c: A2AConfig) -> nn.Module | None:
        """The observation encoder (image + state -> condition); a subclass with its own returns None."""
        return ObsEncoder(c.n_obs_steps, c.encoder, c.feat_dim, cond_dim=c.cond_dim, pool=c.pool)

    def start_and_cond(self, batch, generator=None) -> tuple[torch.Tensor, torch.Tensor]:
        raise NotImplementedError

    def integrate(self, z0, cond):
        z, n = z0, self.c.flow_steps
        for k in range(n):
            tau = torch.full((z.shape[0],), k / n, device=z.device)
            z = z + self.flow(z, tau, cond) / n
        return z

    def loss(self, batch):
        z0, cond = self.start_and_cond(batch)
        z1 = self.chunk_enc(batch["future"])
        tau = torch.rand(z0.shape[0], device=z0.device)
        zt = (1 - tau[:, None]) * z0 + tau[:, None] * z1
        l_flow = F.mse_loss(self.flow(zt, tau, cond), z1 - z0)
        z_hat = self.integrate(z0, cond)
        l_cons = F.mse_loss(z_hat, z1)
        target = batch["future"]
        l_rec = F.l1_loss(self.chunk_dec(z_hat), target) + F.l1_loss(self.chunk_dec(z1), target)
        c = self.c
        total = c.w_flow * l_flow + c.w_cons * l_cons + c.w_rec * l_rec
        return total, {"flow": l_flow.item(), "cons": l_cons.item(), "rec": l_rec.item()}

    def sample(self, batch, generator=None):
        z0, cond = self.start_and_cond(batch, generator)
        return self.chunk_dec(self.integrate(z0, cond))


class A2AModel(LatentFlowModel):
    def __init__(self, c: A2AConfig):
        super().__init__(c)
        # trained with the rest (the reference release detaches it, leaving it at random init)
        self.hist_enc = SequenceEncoder(c.history_steps, channels=c.latent_dim, latent=c.latent_dim)

    def start_and_cond(self, batch, generator=None):
        return self.start_point(batch, generator), self.obs(batch["images"], batch["states"])

    @property
    def batch_independent(self) -> bool:
        """False for the ``shuffle`` start, which pairs each sample with another sample's history."""
        return self.c.start_mode != "shuffle"

    def start_point(self, batch, generator=None) -> torch.Tensor:
        """The flow's start z0 (B, latent) from the encoded history, per ``start_mode``."""
        z_his = self.hist_enc(batch["history"])
        mode = self.c.start_mode
        if mode == "history":
            return z_his
        if mode == "gaussian":
            return randn(z_his.shape, generator, z_his)
        if mode == "gaussian_scaled":
            rms = z_his.pow(2).mean(dim=-1, keepdim=True).sqrt()
            return randn(z_his.shape, generator, z_his) * rms
        if mode == "zero":
            return torch.zeros_like(z_his)
        # shuffle: the history of another sample breaks the history/scene pairing
        return z_his.roll(1, dims=0) if z_his.shape[0] > 1 else self.hist_enc(batch["history"].flip(1))


@POLICIES.register("a2a")
class A2APolicy(TorchPolicy):
    name = "a2a"
    config_cls = A2AConfig

    @classmethod
    def traits(cls, config: dict | None = None) -> dict:
        """Ablation-table columns: the image backbone (``profile`` = the profile's encoder), the
        semantic (object slot) and spatial (anchor) conditioning."""
        return {"backbone": cls.pinned_config.get("encoder", "profile"), "semantic": False, "spatial": False}

    def build_model(self):
        return A2AModel(self.config)


@POLICIES.register("a2a_blind")
class A2ABlindPolicy(A2APolicy):
    """Vision-necessity control: A2A trained and evaluated on constant grey images (any trainable
    policy becomes one with ``--set blind=true``). A task it solves can be solved without looking."""

    name = "a2a_blind"
    pinned_config = {"blind": True}
    control = True
