"""Cascade geometry: a mask -> a crop box -> the resized crop; centroids and crop -> global maps.

Coordinates are continuous pixels of the full image: x to the right, y down, pixel (i, j) covers
[j, j+1) x [i, i+1), so its centre is (j + 0.5, i + 0.5). A box is (x0, y0, w, h) in pixels.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F


def mask_boxes(prob: torch.Tensor, threshold: float = 0.5, margin: float = 5.0, min_frac: float = 0.2,
               max_frac: float = 0.7, empty_frac: float = 0.5) -> tuple[torch.Tensor, torch.Tensor]:
    """prob (B, H, W) in [0, 1] -> boxes (B, 4) (x0, y0, w, h) pixels, found (B,) bool.

    The bounding box of prob > threshold, expanded by ``margin`` pixels on every side, each side
    clamped to [min_frac, max_frac] of the image side around the box centre, then shifted inside
    the image. An empty mask gives the centred box of side ``empty_frac``."""
    b, hh, ww = prob.shape
    on = prob > threshold
    found = on.flatten(1).any(dim=1)
    cols, rows = on.any(dim=1), on.any(dim=2)  # (B, W), (B, H)
    xs = torch.arange(ww, device=prob.device, dtype=torch.float32)
    ys = torch.arange(hh, device=prob.device, dtype=torch.float32)
    big = 1e9
    x_lo = torch.where(cols, xs, big).amin(dim=1)
    x_hi = torch.where(cols, xs, -big).amax(dim=1) + 1
    y_lo = torch.where(rows, ys, big).amin(dim=1)
    y_hi = torch.where(rows, ys, -big).amax(dim=1) + 1
    cx = torch.where(found, (x_lo + x_hi) / 2, ww / 2)
    cy = torch.where(found, (y_lo + y_hi) / 2, hh / 2)
    w = torch.where(found, (x_hi - x_lo + 2 * margin).clamp(min_frac * ww, max_frac * ww),
                    torch.full_like(cx, empty_frac * ww))
    h = torch.where(found, (y_hi - y_lo + 2 * margin).clamp(min_frac * hh, max_frac * hh),
                    torch.full_like(cy, empty_frac * hh))
    x0 = (cx - w / 2).clamp(min=0).minimum(ww - w)
    y0 = (cy - h / 2).clamp(min=0).minimum(hh - h)
    return torch.stack([x0, y0, w, h], dim=1), found


def crop_resize(images: torch.Tensor, boxes: torch.Tensor, size: int, mode: str = "bilinear") -> torch.Tensor:
    """images (B, C, H, W), boxes (B, 4) pixels -> crops (B, C, size, size) (bilinear resampling)."""
    b, _, hh, ww = images.shape
    x0, y0, w, h = boxes.unbind(1)
    theta = torch.zeros(b, 2, 3, device=images.device, dtype=images.dtype)
    theta[:, 0, 0] = w / ww
    theta[:, 0, 2] = (2 * x0 + w) / ww - 1
    theta[:, 1, 1] = h / hh
    theta[:, 1, 2] = (2 * y0 + h) / hh - 1
    grid = F.affine_grid(theta, [b, images.shape[1], size, size], align_corners=False)
    return F.grid_sample(images, grid, mode=mode, padding_mode="border", align_corners=False)


def mask_centroid(prob: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """prob (B, h, w) -> centroid (B, 2) (x, y) in pixels of that map, and its mass (B,)."""
    _, h, w = prob.shape
    xs = torch.arange(w, device=prob.device, dtype=prob.dtype) + 0.5
    ys = torch.arange(h, device=prob.device, dtype=prob.dtype) + 0.5
    mass = prob.sum(dim=(1, 2))
    safe = mass.clamp(min=1e-6)
    cx = (prob.sum(dim=1) * xs).sum(dim=1) / safe
    cy = (prob.sum(dim=2) * ys).sum(dim=1) / safe
    return torch.stack([cx, cy], dim=1), mass


def crop_to_global(p_local: torch.Tensor, boxes: torch.Tensor, crop_size: float) -> torch.Tensor:
    """P_global = O_coarse + s * P_local: (B, 2) pixels of a (crop_size)^2 crop -> full-image pixels."""
    scale = boxes[:, 2:] / crop_size
    return boxes[:, :2] + scale * p_local
