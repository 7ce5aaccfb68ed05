"""Stage 1: distil the CFM on demo frames with the simulator's target masks (in place of SAM3).

The shared recipe and the one training loop (``robustbench_sf.train.fit``). After every epoch two files
are replaced atomically: ``<cfm>.safetensors`` (EMA weights, config and training metadata in the
header) and ``<cfm>.train.safetensors`` (raw weights, EMA, optimiser state, counters), so a killed
distillation resumes at its last finished epoch. A finished CFM is reused by every SlotFlow
variant whose CFM config and dataset match (its file name carries the config hash).
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, safe_open

from robustbench_sf.errors import SfbenchError
from robustbench_sf.policies.slotflow.cfm import CFM, CFMConfig
from robustbench_sf.rollout.seeding import key_entropy
from robustbench_sf.train.checkpoint import atomic_save
from robustbench_sf.train.fit import finished_epochs, fit

FORMAT = "sfbench-cfm-1"


def cfm_path(directory: str | Path, config: CFMConfig, profile: str, dataset_hash: str = "",
             epochs: int | None = None) -> Path:
    """Where the CFM for (config, demo dataset, profile) lives: one file name per combination, and
    per run length when ``epochs`` is not the profile's (``--set cfm_epochs=N``: its own file, so it
    neither reuses nor replaces the default one)."""
    data = f"_{dataset_hash[:6]}" if dataset_hash else ""
    length = f"_e{epochs}" if epochs else ""
    return Path(directory) / f"cfm_{config.backbone}_{config.key()}{data}{length}_{profile}.safetensors"


def read_cfm_meta(path: str | Path) -> dict:
    try:
        with safe_open(str(path), framework="pt") as f:
            meta = json.loads((f.metadata() or {}).get("sfbench_cfm", "{}"))
    except (SafetensorError, OSError, ValueError) as exc:
        raise SfbenchError(f"{path}: not a readable CFM checkpoint ({exc})") from exc
    if meta.get("format") != FORMAT:
        raise SfbenchError(f"{path}: not an sfbench CFM checkpoint")
    return meta


def load_cfm(path: str | Path, device: str = "cpu") -> CFM:
    meta = read_cfm_meta(path)
    cfm = CFM(CFMConfig(**meta["config"])).to(device)
    cfm.load_state_dict(load_file(str(path)))
    return cfm.eval()


def distill_cfm(config: CFMConfig, images: np.ndarray, masks: np.ndarray, path: str | Path, epochs: int,
                recipe, dataset_hash: str = "", device: str = "cpu", progress: bool = True) -> Path:
    """Train a CFM on frames ``images`` (N, H, W, 3) uint8 with ``masks`` (N, H, W) bool; returns ``path``."""
    path = Path(path)
    state_path = path.with_name(path.stem + ".train.safetensors")
    log_path = path.with_name(path.stem + ".log.jsonl")
    if path.exists() and finished_epochs(state_path, epochs) >= epochs:
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(recipe.seed)
    cfm = CFM(config).to(device).train()
    batch = min(recipe.batch_size, len(images))
    steps = len(images) // batch

    def epoch_loss(epoch: int, ema):
        gen = torch.Generator(device=device).manual_seed(key_entropy(recipe.seed, "cfm", epoch) % 2**63)
        perm = np.random.default_rng([recipe.seed, epoch, 1]).permutation(len(images))

        def loss(b: int):
            idx = np.sort(perm[b * batch:(b + 1) * batch])
            ims = torch.as_tensor(images[idx], device=device)
            ms = torch.as_tensor(masks[idx], device=device)
            return cfm.loss(ims, ms, epoch + b / steps, gen, target_backbone=ema.model.backbone)
        return loss

    def save(epoch: int, last: dict, ema) -> None:
        meta = {"format": FORMAT, "config": dataclasses.asdict(config), "epochs": epoch + 1,
                "epochs_planned": epochs, "dataset_hash": dataset_hash, "final_losses": last,
                "fg_votes": {"coarse": ema.model.coarse.fg_votes.tolist(),
                             "fine": ema.model.fine.fg_votes.tolist()}}
        atomic_save(ema.model.state_dict(), {"sfbench_cfm": json.dumps(meta)}, path)

    fit(cfm, [p for p in cfm.parameters() if p.requires_grad], epochs=epochs, steps_per_epoch=steps,
        batch_size=batch, epoch_loss=epoch_loss, save=save, state_path=state_path, log_path=log_path,
        recipe=recipe, progress=progress,
        description="distil CFM")
    return path
