"""Training-time image augmentation shared by every image policy.

Random shift (DrQ, Kostrikov et al. 2020; robomimic's crop randomiser and Diffusion Policy's random
crop do the same job): each sample's frames move by one integer offset (dy, dx) drawn uniformly in
[-pad, pad] pixels, the border repeated. With 50 demos a small image encoder otherwise memorises
the demo frames: on close_box the quick-profile policies then read the hinge side for some sides
and not for others (see docs/results/close_box_sighted_ceiling.md)."""
from __future__ import annotations

import torch


def random_shift(images: torch.Tensor, pad: int, generator: torch.Generator | None = None) -> torch.Tensor:
    """uint8 (or float) images (B, T, H, W, C) -> same shape and dtype, each sample's T frames shifted by
    one offset in [-pad, pad] px per axis (border pixels repeated). ``pad`` 0 returns the input."""
    if pad <= 0:
        return images
    b, _, h, w, _ = images.shape
    dev = images.device
    off = torch.randint(-pad, pad + 1, (2, b), generator=generator, device="cpu").to(dev)
    rows = (torch.arange(h, device=dev)[None] + off[0][:, None]).clamp(0, h - 1)  # (B, H)
    cols = (torch.arange(w, device=dev)[None] + off[1][:, None]).clamp(0, w - 1)  # (B, W)
    bi = torch.arange(b, device=dev)[:, None, None]
    # (B, T, H, W, C) -> index (B, H, W) over the sample, row and column axes, T and C carried along
    moved = images.movedim(1, 3)  # (B, H, W, T, C)
    out = moved[bi, rows[:, :, None], cols[:, None, :]]
    return out.movedim(3, 1).contiguous()
