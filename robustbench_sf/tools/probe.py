"""Does this policy look? How much a trained policy's actions move when one input is taken away.

On held-out frames (fresh expert episodes, never in the training demos) each probe edits one input
of the policy's windows; the table reports the mean absolute change of the predicted chunk in
normalised action units ([-1, 1] per dimension), beside the change between two samples of the
unedited windows (the policy's own sampling noise: zero for deterministic flows). A probe whose
change is not well above that noise shows an input the policy ignores.

Generic probes (any TorchPolicy): image greyed, history shuffled across frames, history at the
training mid-range (normalised zero), state at the training mid-range. A policy class adds its own
through ``extra_probes(policy)``: name -> function(model features dict) -> edited dict (SlotFlow:
anchor shifted by 10 % of the image, the object slot of another frame).
"""
from __future__ import annotations

import contextlib
import tempfile
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from robustbench_sf.errors import SfbenchError

GREY = 128


def held_out_windows(policy, task: str, episodes: int = 4, frames: int = 64, image_size: int | None = None,
                     seed: int = 10**6) -> dict[str, np.ndarray]:
    """``frames`` windows (stacked, leading batch axis) from ``episodes`` fresh expert episodes of
    ``task`` (scene seeds never used for demos), shaped for ``policy``; histories padded as the
    runner pads them for this policy."""
    from robustbench_sf.train.data import DemoDataset
    from robustbench_sf.train.demos import generate_demos

    with tempfile.TemporaryDirectory() as tmp:
        generate_demos(task, episodes, Path(tmp) / "probe", seed=seed, image_size=image_size, progress=False)
        c = policy.config
        ds = DemoDataset(Path(tmp) / "probe", c.n_obs_steps, c.history_steps, c.horizon)
        ds.action_center = policy.action_norm.center  # pad as the runner pads for this policy
        idx = np.linspace(0, len(ds) - 1, min(frames, len(ds))).round().astype(int)
        batch = ds.batch(idx)
    return {k: batch[k] for k in ("images", "states", "history")}


def _sample(policy, windows: dict, seed: int) -> np.ndarray:
    """Normalised action chunks (B, T_p, 7) for stacked windows, noise from ``seed``."""
    batch = policy.to_batch(windows)
    gen = torch.Generator(device=policy.device).manual_seed(seed)
    with torch.no_grad():
        return policy.model.sample(batch, gen).float().cpu().numpy()


def generic_probes(policy) -> dict[str, Callable[[dict], dict]]:
    """name -> window edit, for any trainable policy."""
    center_a = policy.action_norm.center.astype(np.float32)
    center_s = policy.state_norm.center.astype(np.float32)
    return {
        "image greyed": lambda w: {**w, "images": np.full_like(w["images"], GREY)},
        "history shuffled (other frame's)": lambda w: {**w, "history": np.roll(w["history"], 1, axis=0)},
        "history zeroed (training mid-range)": lambda w: {**w, "history": np.broadcast_to(
            center_a, w["history"].shape).copy()},
        "state zeroed (training mid-range)": lambda w: {**w, "states": np.broadcast_to(
            center_s, w["states"].shape).copy()},
    }


def probe(policy, windows: dict, seed: int = 0) -> list[dict]:
    """Rows {probe, change, ratio}: mean |a_edit - a| (normalised), and that over the noise row."""
    if not hasattr(policy, "model"):
        raise SfbenchError(f"policy '{policy.name}' has no trainable model to probe")
    base = _sample(policy, windows, seed)
    noise = float(np.abs(_sample(policy, windows, seed + 1) - base).mean())
    rows = [{"probe": "sampling noise (unedited, another seed)", "change": noise, "ratio": 1.0 if noise else None}]

    def add(name, chunk):
        change = float(np.abs(chunk - base).mean())
        rows.append({"probe": name, "change": change, "ratio": change / noise if noise > 0 else None})

    for name, edit in generic_probes(policy).items():
        add(name, _sample(policy, edit(windows), seed))
    extra = getattr(policy, "extra_probes", None)
    for name, edit in (extra() if extra else {}).items():
        with feature_edit(policy.model, edit):
            add(name, _sample(policy, windows, seed))
    return rows


@contextlib.contextmanager
def feature_edit(model, edit):
    """Install ``edit`` as the model's ``feature_edit`` hook for the duration of the block."""
    old = getattr(model, "feature_edit", None)
    model.feature_edit = edit
    try:
        yield
    finally:
        model.feature_edit = old


def to_markdown(rows: list[dict], title: str = "") -> str:
    lines = ([f"{title}\n"] if title else []) + ["| probe | mean abs change (normalised) | x noise |", "|---|---|---|"]
    for r in rows:
        ratio = "-" if r["ratio"] is None else f"{r['ratio']:.1f}"
        lines.append(f"| {r['probe']} | {r['change']:.4f} | {ratio} |")
    return "\n".join(lines)
