"""Base of the trainable policies: a frozen config, an nn.Module, a normaliser, ``act()``.

A trainable policy module defines ``Config`` (a ``TorchPolicyConfig`` subclass) and a model with
    loss(batch) -> (scalar tensor, {name: float})     batch: see ``to_batch``
    sample(batch, generator) -> (B, T_p, 7)            normalised actions
Batches hold torch tensors: images uint8 (B, T, H, W, 3), states (B, T, 7), history (B, T_h, 7),
future (B, T_p, 7); states, history and future are normalised to [-1, 1].
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import torch
from torch import nn

from robustbench_sf.api import TrainablePolicy, kind_of
from robustbench_sf.policies.base import ACTION_DIM, STATE_DIM
from robustbench_sf.policies.nn.image_aug import random_shift
from robustbench_sf.policies.nn.normalizer import MinMaxNormalizer

BLIND_GREY = 128  #: the uint8 value of every pixel a blind policy sees


@dataclass(frozen=True)
class TorchPolicyConfig:
    n_obs_steps: int = 2
    """Observation frames per window (the paper: 8; CPU profiles use fewer)."""
    history_steps: int = 8
    """T_h: executed actions in the history buffer."""
    horizon: int = 8
    """T_p: actions predicted per chunk."""
    n_action_steps: int = 8
    """Actions of each chunk executed before re-planning."""
    encoder: str = "cnn"
    """Image encoder: 'cnn' (CPU default) or 'resnet18' (GroupNorm, the paper's)."""
    feat_dim: int = 128
    """Per-frame image feature size."""
    cond_dim: int = 512
    """Observation condition size."""
    pool: str = "spatial_softmax"
    """How an image encoder turns its feature map into a vector: 'spatial_softmax' (keypoints:
    expected x, y of 32 learned feature maps, as robomimic / Diffusion Policy observers do; keeps
    where things are) or 'avg' (global average pooling: discards position)."""
    shift_pad: int = 0
    """Training-time random shift (pixels, per axis; 0 = off) of each sample's frames, border
    repeated (DrQ / robomimic crop randomiser); evaluation never shifts."""
    blind: bool = False
    """Vision-necessity control: every image is replaced by a constant grey frame, at training and
    at evaluation; everything else is identical."""


class TorchPolicy(TrainablePolicy):
    """Wraps a model + normalisers behind the Policy interface. Subclasses set ``config_cls`` and
    implement ``build_model``."""

    trainable: ClassVar[bool] = True
    config_cls: ClassVar[type[TorchPolicyConfig]] = TorchPolicyConfig
    pinned_config: ClassVar[dict] = {}
    """Config fields a registered variant fixes (applied to the default config; profiles leave them)."""

    def __init__(self, config: TorchPolicyConfig | None = None, action_norm: MinMaxNormalizer | None = None,
                 state_norm: MinMaxNormalizer | None = None, device: str = "cpu", **overrides):
        base = config or dataclasses.replace(self.config_cls(), **self.pinned_config)
        self.config = dataclasses.replace(base, **overrides) if overrides else base
        c = self.config
        self.n_obs_steps, self.history_steps, self.horizon = c.n_obs_steps, c.history_steps, c.horizon
        self.n_action_steps = c.n_action_steps
        ident = MinMaxNormalizer(-np.ones(ACTION_DIM), np.ones(ACTION_DIM))
        self.action_norm = action_norm or ident
        self.state_norm = state_norm or MinMaxNormalizer(-np.ones(STATE_DIM), np.ones(STATE_DIM))
        self.device = torch.device(device)
        self.model: nn.Module = self.build_model().to(self.device)
        self.model.eval()

    @classmethod
    def config_of(cls, config: dict | None = None):
        """The config a checkpoint header's ``config`` dict describes (unknown fields ignored;
        None: the class's defaults with its pinned fields)."""
        base = dataclasses.replace(cls.config_cls(), **cls.pinned_config)
        if not config:
            return base
        known = set(cls.config_cls.__dataclass_fields__)
        return dataclasses.replace(base, **{k: v for k, v in config.items() if k in known})

    @classmethod
    def summary(cls, config: dict | None = None) -> dict:
        c = cls.config_of(config)
        steps = getattr(c, "flow_steps", getattr(c, "steps", 0))
        return {"steps": steps, "T_h": c.history_steps, "T_p": c.horizon, "n_action_steps": c.n_action_steps,
                "kind": "control" if kind_of(cls).control else
                "ablation" if kind_of(cls).ablation else "trainable"}

    def build_model(self) -> nn.Module:
        raise NotImplementedError

    @property
    def inference_steps(self) -> int:  # type: ignore[override]
        return int(getattr(self.model, "inference_steps", 0))

    def pad_action(self, state: np.ndarray) -> np.ndarray:
        from robustbench_sf.api import hold_action
        return hold_action(state, self.action_norm.center)

    def to_batch(self, windows: dict) -> dict[str, torch.Tensor]:
        """Stacked numpy windows (leading batch dim) -> normalised tensors on the device
        (images replaced by constant grey when the config is ``blind``)."""
        images = windows["images"]
        if self.config.blind:
            images = np.full_like(images, BLIND_GREY)
        out = {"images": torch.as_tensor(images, device=self.device),
               "states": torch.as_tensor(self.state_norm.normalize(windows["states"]), dtype=torch.float32,
                                         device=self.device),
               "history": torch.as_tensor(self.action_norm.normalize(windows["history"]), dtype=torch.float32,
                                          device=self.device)}
        if "future" in windows:
            out["future"] = torch.as_tensor(self.action_norm.normalize(windows["future"]), dtype=torch.float32,
                                            device=self.device)
        return out

    def train_batch(self, windows: dict) -> dict[str, torch.Tensor]:
        """``to_batch`` plus the training-time augmentation (random shift by ``shift_pad`` px, drawn
        from torch's global generator, which the training loop seeds per epoch)."""
        batch = self.to_batch(windows)
        batch["images"] = random_shift(batch["images"], self.config.shift_pad)
        return batch

    @property
    def batches(self) -> bool:  # type: ignore[override]
        """Batched sampling is exact per episode (each window's noise from its own generator)
        unless the model couples the samples of a batch (A2A's ``shuffle`` start)."""
        return bool(getattr(self.model, "batch_independent", True))

    def _generator(self, rng: np.random.Generator) -> torch.Generator:
        return torch.Generator(device=self.device).manual_seed(int(rng.integers(2**63)))

    inference_rows: int = 10
    """Rows of every evaluation forward pass of a policy that ``batches``: windows go through the
    network in groups of exactly this many, the last group padded with copies of its first window
    (their outputs dropped). BLAS picks its kernel and summation order by the matrix shapes, so a
    row's result depends on how many rows share the call (measured here: batch 1, 2-15 and 16 give
    three different answers, ~4e-7 apart, which a closed-loop episode amplifies into another
    trajectory), never on the other rows' values or its position. A fixed row count therefore makes
    every chunk, and so every record, a function of its episode key alone: the same at ``--batch 1``
    and ``--batch 10``, beside any other episodes, and after some of them ended. 10 is the default
    ``--batch``, so full rounds there cost nothing extra; ``sfbench latency`` sets 1."""

    @torch.no_grad()
    def act(self, window, rng):
        return self.act_batch([window], [rng])[0]

    @torch.no_grad()
    def act_batch(self, windows, rngs):
        """One (T_p, 7) chunk per window; window i's noise comes from its own generator ``rngs[i]``
        and the network always sees ``inference_rows`` rows, so a chunk depends on its window and
        rng only. A model that couples the samples of a batch (``batches`` False) is called on
        each window alone."""
        keys = ("images", "states", "history")
        if not self.batches:
            return [self._sample([window], [self._generator(rng)])[0] for window, rng in zip(windows, rngs)]
        rows, out = max(1, int(self.inference_rows)), []
        for start in range(0, len(windows), rows):
            group = [{k: np.asarray(w[k]) for k in keys} for w in windows[start:start + rows]]
            gens = [self._generator(r) for r in rngs[start:start + rows]]
            real = len(group)
            group += [group[0]] * (rows - real)
            gens += [torch.Generator(device=self.device).manual_seed(0) for _ in range(rows - real)]
            out.extend(self._sample(group, gens)[:real])
        return out

    def _sample(self, windows: list[dict], generators: list) -> list[np.ndarray]:
        batch = self.to_batch({k: np.stack([w[k] for w in windows]) for k in ("images", "states", "history")})
        chunks = self.model.sample(batch, generators if len(generators) > 1 else generators[0])
        return list(self.action_norm.unnormalize(chunks.float().cpu().numpy()).astype(np.float32))


def randn(shape, generator, like: torch.Tensor) -> torch.Tensor:
    """Gaussian noise of ``shape`` (B, ...) like ``like``. ``generator``: None (global), one
    ``torch.Generator`` for the whole tensor, or a list of B generators, row i drawn from the i-th
    (batched inference: each episode's noise from its own stream, as at batch size 1)."""
    if isinstance(generator, (list, tuple)):
        if len(generator) != shape[0]:
            raise ValueError(f"{len(generator)} generators for a batch of {shape[0]}")
        return torch.cat([torch.randn((1, *shape[1:]), generator=g, device=like.device, dtype=like.dtype)
                          for g in generator])
    return torch.randn(shape, generator=generator, device=like.device, dtype=like.dtype)
