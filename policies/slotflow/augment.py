"""Stage-1 augmentations, batched in torch. Images (B, 3, H, W) in [-1, 1], masks (B, 1, H, W) in {0, 1}.

``geometric`` moves image and mask together (flip, rotation, translation, scale: the reference's
ranges, milder by default); ``photometric`` changes colours only; ``replace_background`` pastes a
random procedural background (flat colour, low-frequency noise, or a checkerboard) outside the mask
with probability p. Each takes an explicit ``torch.Generator``.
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


def random_backgrounds(b: int, h: int, w: int, g: torch.Generator, like: torch.Tensor) -> torch.Tensor:
    """(b, 3, h, w) in [-1, 1]: a third flat colours, a third low-frequency noise, a third checkers."""
    colour = _u(6 * b, -1, 1, g, like).view(b, 2, 3, 1, 1)
    noise = F.interpolate(_u(b * 3 * 16, -1, 1, g, like).view(b, 3, 4, 4), size=(h, w), mode="bilinear",
                          align_corners=False)
    period = _u(b, 4, 16, g, like).view(b, 1, 1, 1)
    ys = torch.arange(h, device=like.device, dtype=like.dtype).view(1, 1, h, 1)
    xs = torch.arange(w, device=like.device, dtype=like.dtype).view(1, 1, 1, w)
    checker = ((torch.floor(xs / period) + torch.floor(ys / period)) % 2)
    checkers = colour[:, 0] * checker + colour[:, 1] * (1 - checker)
    kind = torch.randint(0, 3, (b,), generator=g, device=like.device).view(b, 1, 1, 1)
    flat = colour[:, 0].expand(-1, -1, h, w)
    return torch.where(kind == 0, flat, torch.where(kind == 1, noise, checkers))


def replace_background(images, masks, g, p: float = 0.5):
    b, _, h, w = images.shape
    use = (_u(b, 0, 1, g, images) < p).view(b, 1, 1, 1)
    bg = random_backgrounds(b, h, w, g, images)
    keep = masks.bool() | ~use
    return torch.where(keep, images, bg)
