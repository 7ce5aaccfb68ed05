"""Stage-1 augmentations, batched in torch. Images (B, 3, H, W) in [-1, 1], masks (B, 1, H, W) in {0, 1}.

``geometric`` moves image and mask together (flip, rotation, translation, scale: the reference's
ranges, milder by default); ``photometric`` changes colours only; ``replace_background`` pastes a
background from ``FAMILIES`` (rings, blobs, another frame: none of them an evaluation texture)
outside the mask with probability p. Each takes an explicit ``torch.Generator``.
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F


def _u(n: int, lo: float, hi: float, g: torch.Generator, like: torch.Tensor) -> torch.Tensor:
    return torch.rand(n, generator=g, device=like.device, dtype=like.dtype) * (hi - lo) + lo


def geometric(images, masks, g, rotation_deg: float = 20.0, translation: float = 0.15,
              scale: tuple[float, float] = (0.8, 1.25), flip: bool = False):
    b = images.shape[0]
    ang = _u(b, -1, 1, g, images) * math.radians(rotation_deg)
    s = torch.exp(_u(b, math.log(scale[0]), math.log(scale[1]), g, images))
    sign = torch.where(_u(b, 0, 1, g, images) < 0.5, -1.0, 1.0) if flip else torch.ones_like(s)
    theta = torch.zeros(b, 2, 3, device=images.device, dtype=images.dtype)
    theta[:, 0, 0] = torch.cos(ang) / s * sign
    theta[:, 0, 1] = -torch.sin(ang) / s
    theta[:, 1, 0] = torch.sin(ang) / s * sign
    theta[:, 1, 1] = torch.cos(ang) / s
    theta[:, :, 2] = _u(2 * b, -1, 1, g, images).view(b, 2) * translation * 2
    grid = F.affine_grid(theta, list(images.shape), align_corners=False)
    img = F.grid_sample(images, grid, padding_mode="border", align_corners=False)
    msk = (F.grid_sample(masks, grid, padding_mode="zeros", align_corners=False) > 0.5).to(masks.dtype)
    return img, msk


def photometric(images, g, brightness: float = 0.4, contrast: float = 0.4, tint: float = 0.2):
    b = images.shape[0]
    x = (images + 1) / 2
    x = x * _u(b, 1 - brightness, 1 + brightness, g, images).view(b, 1, 1, 1)
    mean = x.mean(dim=(1, 2, 3), keepdim=True)
    x = (x - mean) * _u(b, 1 - contrast, 1 + contrast, g, images).view(b, 1, 1, 1) + mean
    x = x * _u(3 * b, 1 - tint, 1 + tint, g, images).view(b, 3, 1, 1)
    return x.clamp(0, 1) * 2 - 1


FAMILIES = ("rings", "blobs", "other_frame")
"""Background families of the CFM's replacement augmentation. Disjoint by construction from the
evaluation's background textures (``perturbations/textures.py``: checker, stripes, gradient,
noise, dots), so level 1-3 test backgrounds stay unseen by the CFM."""


def random_backgrounds(b: int, h: int, w: int, g: torch.Generator, like: torch.Tensor,
                       others: torch.Tensor | None = None) -> torch.Tensor:
    """(b, 3, h, w) in [-1, 1], one of ``FAMILIES`` per sample: concentric two-colour rings about a
    random centre, three soft colour blobs, or (with ``others``, (b, 3, h, w)) another frame of the
    batch turned upside down and mirrored."""
    colour = _u(6 * b, -1, 1, g, like).view(b, 2, 3, 1, 1)
    ys = torch.linspace(0, 1, h, device=like.device, dtype=like.dtype).view(1, 1, h, 1)
    xs = torch.linspace(0, 1, w, device=like.device, dtype=like.dtype).view(1, 1, 1, w)
    centre = _u(2 * b, 0, 1, g, like).view(b, 2, 1, 1)
    radius = ((xs - centre[:, :1]) ** 2 + (ys - centre[:, 1:]) ** 2).sqrt()
    period = _u(b, 0.05, 0.25, g, like).view(b, 1, 1, 1)
    ring = (torch.sin(2 * math.pi * radius / period) > 0).to(like.dtype)
    rings = colour[:, 0] * ring + colour[:, 1] * (1 - ring)
    blobs = torch.zeros(b, 3, h, w, device=like.device, dtype=like.dtype)
    weight = torch.zeros(b, 1, h, w, device=like.device, dtype=like.dtype)
    for _ in range(3):
        c = _u(2 * b, 0, 1, g, like).view(b, 2, 1, 1)
        sigma = _u(b, 0.1, 0.35, g, like).view(b, 1, 1, 1)
        k = torch.exp(-((xs - c[:, :1]) ** 2 + (ys - c[:, 1:]) ** 2) / (2 * sigma ** 2))
        blobs = blobs + k * _u(3 * b, -1, 1, g, like).view(b, 3, 1, 1)
        weight = weight + k
    blobs = blobs / weight.clamp(min=1e-3)
    kinds = 3 if others is not None else 2
    kind = torch.randint(0, kinds, (b,), generator=g, device=like.device).view(b, 1, 1, 1)
    out = torch.where(kind == 0, rings, blobs)
    if others is not None:
        out = torch.where(kind == 2, others.roll(1, 0).flip(-1, -2), out)
    return out


def replace_background(images, masks, g, p: float = 0.5):
    b, _, h, w = images.shape
    use = (_u(b, 0, 1, g, images) < p).view(b, 1, 1, 1)
    bg = random_backgrounds(b, h, w, g, images, others=images)
    keep = masks.bool() | ~use
    return torch.where(keep, images, bg)
