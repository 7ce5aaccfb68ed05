"""``sfbench cfm-eval``: the CFM on its own, on held-out frames under each condition.

Frames come from scripted-expert episodes under the condition (episode keys with purpose
"cfm_eval", never used for demos), every ``every``-th control step. Per condition:
    mask IoU          predicted foreground (probability > 0.5, fine stage pasted back) vs the
                      renderer's target mask, full-image pixels
    coarse IoU        the same for the coarse stage
    centroid error    |predicted centroid - centroid of the true mask|, pixels of the camera image
    crop recall       fraction of the true mask inside the crop box
An overlay picture shows, per condition, a few frames with the predicted mask (magenta tint, white
outline), the crop box (yellow) and the predicted (white cross) and true (green dot) centroids,
each edged in black so it shows on any object colour.
"""
from __future__ import annotations

from contextlib import nullcontext
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from PIL import Image, ImageDraw

from robustbench_sf.errors import SfbenchError
from robustbench_sf.policies.slotflow.cascade import mask_centroid
from robustbench_sf.protocol.conditions import get_condition
from robustbench_sf.rollout.seeding import EpisodeStreams
from robustbench_sf.train.demos import expert_episode, make_task
from robustbench_sf.util.progress import progress_bar

TILE = 168  #: pixels per overlay tile


def load_any_cfm(path: str | Path):
    """A SlotFlow policy checkpoint or a CFM file -> (cfm, use_crop, image_size or None)."""
    from robustbench_sf.policies.slotflow.distill import load_cfm, read_cfm_meta
    from robustbench_sf.train.checkpoint import load_policy, read_meta

    try:
        read_cfm_meta(path)
        return load_cfm(path), True, None
    except SfbenchError:
        meta = read_meta(path)
        policy = load_policy(path)
        if not hasattr(policy.model, "cfm"):
            raise SfbenchError(f"{path} holds a '{meta['policy']}' policy, which has no CFM") from None
        return policy.model.cfm, policy.config.crop, meta.get("train", {}).get("image_size")


def frame_metrics(out, masks: torch.Tensor) -> dict[str, np.ndarray]:
    """Per-frame metrics of a CFMOutput against true masks (B, H, W) bool."""
    h, w = masks.shape[1:]
    pred, coarse = out.mask_prob > 0.5, out.coarse_prob > 0.5

    def iou(p):
        return ((p & masks).sum((1, 2)) / (p | masks).sum((1, 2)).clamp(min=1)).numpy()

    true_c, _ = mask_centroid(masks.float())
    err = (out.centroid * torch.tensor([w, h]) - true_c).norm(dim=1).numpy()
    x0, y0, bw, bh = out.box.unbind(1)
    xs, ys = torch.arange(w) + 0.5, torch.arange(h) + 0.5
    inside = (((xs[None] >= x0[:, None]) & (xs[None] <= (x0 + bw)[:, None]))[:, None, :]
              & ((ys[None] >= y0[:, None]) & (ys[None] <= (y0 + bh)[:, None]))[:, :, None])
    recall = ((inside & masks).sum((1, 2)) / masks.sum((1, 2)).clamp(min=1)).numpy()
    return {"iou": iou(pred), "coarse_iou": iou(coarse), "centroid_px": err, "crop_recall": recall}


MASK_RGB = np.array([255, 0, 255])
"""Magenta: no task object, table or evaluation texture uses it, so the mask shows on any object."""


def overlay(image: np.ndarray, out, i: int, true_mask: np.ndarray) -> Image.Image:
    """One tile: the predicted mask tinted magenta with its outline in white, the crop box
    (yellow), the true centroid (green dot) and the predicted one (white cross); every mark has a
    black border so it shows on red, blue and yellow objects alike."""
    h, w = image.shape[:2]
    tint = image.astype(np.float32)
    pred = out.mask_prob[i].numpy() > 0.5
    tint[pred] = 0.5 * tint[pred] + 0.5 * MASK_RGB
    inner = pred.copy()
    inner[1:-1, 1:-1] = pred[1:-1, 1:-1] & pred[:-2, 1:-1] & pred[2:, 1:-1] & pred[1:-1, :-2] & pred[1:-1, 2:]
    tint[pred & ~inner] = 255.0  # the mask's outline
    tile = Image.fromarray(tint.astype(np.uint8)).resize((TILE, TILE), Image.NEAREST)
    d, s = ImageDraw.Draw(tile), TILE / w
    x0, y0, bw, bh = (float(v) for v in out.box[i])
    d.rectangle([x0 * s - 1, y0 * s - 1, (x0 + bw) * s + 1, (y0 + bh) * s + 1], outline=(0, 0, 0), width=4)
    d.rectangle([x0 * s, y0 * s, (x0 + bw) * s, (y0 + bh) * s], outline=(255, 230, 0), width=2)
    ty, tx = np.nonzero(true_mask)
    if len(tx):
        gx, gy = (tx.mean() + 0.5) * s, (ty.mean() + 0.5) * s
        d.ellipse([gx - 5, gy - 5, gx + 5, gy + 5], fill=(0, 230, 0), outline=(0, 0, 0), width=2)
    px, py = float(out.centroid[i, 0]) * w * s, float(out.centroid[i, 1]) * h * s
    for colour, width in (((0, 0, 0), 5), ((255, 255, 255), 2)):
        d.line([px - 7, py, px + 7, py], fill=colour, width=width)
        d.line([px, py - 7, px, py + 7], fill=colour, width=width)
    return tile


def cfm_eval(task: str, checkpoint: str | Path, conditions: Sequence[str], episodes: int = 3, every: int = 10,
             seed: int = 1000, picture: str | Path | None = None, tiles_per_condition: int = 4,
             conditions_file: str | None = None, progress: bool = True) -> list[dict]:
    if episodes <= 0 or every <= 0:
        raise SfbenchError("--episodes and --every must be positive")
    cfm, crop, size = load_any_cfm(checkpoint)
    env = make_task(task, **({"image_size": size} if size else {})).make_env()
    rows, tiles = [], []
    bar = progress_bar(progress)
    with bar or nullcontext(), torch.no_grad():
        job = bar.add_task(f"cfm-eval {task}", total=len(conditions) * episodes, info="") if bar else None
        for name in conditions:
            perturbations = get_condition(name, conditions_file).build()
            parts: dict[str, list] = {}
            shown = []
            for i in range(episodes):
                ep = expert_episode(env, EpisodeStreams(seed, task, name, i, "cfm_eval"), perturbations,
                                    record=True).episode
                keep = [t for t in range(0, len(ep), every) if ep.masks[t].any()]
                images, masks = torch.as_tensor(ep.images[keep]), torch.as_tensor(ep.masks[keep])
                out = cfm.encode(images, crop=crop)
                for k, v in frame_metrics(out, masks).items():
                    parts.setdefault(k, []).append(v)
                if len(shown) < tiles_per_condition:
                    j = (3 * len(keep)) // 4  # late enough to show a mid-rollout displacement
                    shown.append(overlay(ep.images[keep[j]], out, j, ep.masks[keep[j]]))
                if bar:
                    bar.update(job, advance=1, info=name)
            m = {k: np.concatenate(v) for k, v in parts.items()}
            rows.append({"condition": name, "frames": len(m["iou"]), "mask_iou": float(m["iou"].mean()),
                         "coarse_iou": float(m["coarse_iou"].mean()),
                         "centroid_px_median": float(np.median(m["centroid_px"])),
                         "centroid_px_mean": float(m["centroid_px"].mean()),
                         "crop_recall": float(m["crop_recall"].mean())})
            tiles.append((name, shown))
    env.close()
    if picture:
        _write_picture(tiles, picture, task)
    return rows


def _write_picture(tiles, path, task: str) -> Path:
    cols = max(len(t) for _, t in tiles)
    label = 90
    grid = Image.new("RGB", (label + cols * TILE, len(tiles) * TILE + 18), (20, 20, 20))
    d = ImageDraw.Draw(grid)
    for r, (name, shown) in enumerate(tiles):
        d.text((4, r * TILE + TILE // 2), name, fill=(255, 255, 255))
        for c, tile in enumerate(shown):
            grid.paste(tile, (label + c * TILE, r * TILE))
    d.text((4, len(tiles) * TILE + 3), f"{task}: mask blue, crop yellow, centroid red (true: green)",
           fill=(255, 255, 255))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    grid.save(path)
    return path


def to_markdown(rows: list[dict]) -> str:
    lines = ["| condition | frames | mask IoU | coarse IoU | centroid err. median (px) | mean (px) | crop recall |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['condition']} | {r['frames']} | {r['mask_iou']:.3f} | {r['coarse_iou']:.3f} | "
                     f"{r['centroid_px_median']:.2f} | {r['centroid_px_mean']:.2f} | {r['crop_recall']:.3f} |")
    return "\n".join(lines)
