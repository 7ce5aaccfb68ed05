"""Procedural textures for background swaps: families training never sees (the default arena uses
photographic plaster/ceramic/wood textures). Every texture is a pure function of its parameters."""
from __future__ import annotations

import numpy as np

KINDS = ("checker", "stripes", "gradient", "noise", "dots")


def draw_params(rng: np.random.Generator) -> dict:
    """Parameters of one random texture (JSON-able)."""
    kind = KINDS[int(rng.integers(len(KINDS)))]
    colors = rng.integers(0, 256, size=(2, 3)).tolist()
    return {"kind": kind, "colors": colors, "scale": float(rng.uniform(4, 24)),
            "angle": float(rng.uniform(0, np.pi)), "seed": int(rng.integers(2**31))}


def make_texture(params: dict, height: int, width: int, max_side: int = 256) -> np.ndarray:
    """(height, width, 3) uint8 texture from ``draw_params`` output, computed at most ``max_side``
    pixels a side and upsampled (nearest) to the texture's size: cheap at 1k+ texture sizes."""
    f = max(1, -(-max(height, width) // max_side))
    small = _pattern(params, -(-height // f), -(-width // f))
    return np.repeat(np.repeat(small, f, axis=0), f, axis=1)[:height, :width]


def _pattern(params: dict, height: int, width: int) -> np.ndarray:
    y, x = np.mgrid[0:height, 0:width].astype(np.float32) / max(height, width)
    a, s = params["angle"], params["scale"]
    u = x * np.cos(a) + y * np.sin(a)
    v = -x * np.sin(a) + y * np.cos(a)
    kind = params["kind"]
    if kind == "checker":
        t = ((np.floor(u * s) + np.floor(v * s)) % 2).astype(np.float32)
    elif kind == "stripes":
        t = (np.sin(u * s * 2 * np.pi) > 0).astype(np.float32)
    elif kind == "gradient":
        t = (u - u.min()) / max(float(np.ptp(u)), 1e-6)
    elif kind == "dots":
        t = ((np.sin(u * s * 2 * np.pi) * np.sin(v * s * 2 * np.pi)) > 0.5).astype(np.float32)
    else:  # smooth value noise
        cells = max(2, int(s))
        grid = np.random.default_rng(params["seed"]).random((cells + 1, cells + 1)).astype(np.float32)
        gy, gx = y * cells, x * cells
        iy, ix = np.minimum(gy.astype(int), cells - 1), np.minimum(gx.astype(int), cells - 1)
        fy, fx = gy - iy, gx - ix
        t = (grid[iy, ix] * (1 - fx) * (1 - fy) + grid[iy, ix + 1] * fx * (1 - fy)
             + grid[iy + 1, ix] * (1 - fx) * fy + grid[iy + 1, ix + 1] * fx * fy)
    c0, c1 = (np.asarray(c, np.float32) for c in params["colors"])
    return (c0 + t[..., None] * (c1 - c0)).clip(0, 255).astype(np.uint8)
