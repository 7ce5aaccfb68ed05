"""Stage 1: distil the CFM on demo frames with the simulator's target masks (in place of SAM3).

The shared recipe (AdamW, warm-up + cosine, EMA, seed 42, batch 32). After every epoch two files
are replaced atomically: ``<cfm>.safetensors`` (EMA weights, config and training metadata in the
header) and ``<cfm>.train.safetensors`` (raw weights, EMA, optimiser state, counters), so a killed
distillation resumes at its last finished epoch. A finished CFM is reused by every SlotFlow
variant whose CFM config and dataset match (its file name carries the config hash).
"""
from __future__ import annotations

import dataclasses
import json
import time
from contextlib import nullcontext
from pathlib import Path

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, safe_open

from robustbench_sf.policies.nn.ema import EMA
from robustbench_sf.policies.slotflow.cfm import CFM, CFMConfig
from robustbench_sf.checkpoint import atomic_save
from robustbench_sf.errors import SfbenchError
from robustbench_sf.progress import progress_bar
from robustbench_sf.seeding import key_entropy

FORMAT = "sfbench-cfm-1"


def cfm_path(directory: str | Path, config: CFMConfig, profile: str, dataset_hash: str = "") -> Path:
    """Where the CFM for (config, demo dataset, profile) lives: one file name per combination."""
    data = f"_{dataset_hash[:6]}" if dataset_hash else ""
    return Path(directory) / f"cfm_{config.backbone}_{config.key()}{data}_{profile}.safetensors"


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
    from robustbench_sf.training import finished_epochs, load_state, lr_lambda, state_tensors

    path = Path(path)
    state_path = path.with_name(path.stem + ".train.safetensors")
    log_path = path.with_name(path.stem + ".log.jsonl")
    if path.exists() and finished_epochs(state_path) >= epochs:
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(recipe.seed)
    cfm = CFM(config).to(device).train()
    params = [p for p in cfm.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=recipe.lr, weight_decay=recipe.weight_decay, betas=recipe.betas)
    batch = min(recipe.batch_size, len(images))
    steps = len(images) // batch
    total = epochs * steps
    ema = EMA(cfm, power=recipe.ema_power)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lr_lambda(recipe.warmup_steps, total))
    start = 0
    if state_path.exists():
        meta = load_state(state_path, cfm, ema, opt)
        start = meta["epoch"]
        sched = torch.optim.lr_scheduler.LambdaLR(opt, lr_lambda(recipe.warmup_steps, total),
                                                  last_epoch=meta["sched_step"] - 1)
    elif log_path.exists():
        log_path.unlink()
    bar = progress_bar(progress, speed=True)
    job = bar.add_task("distil CFM", total=total, completed=start * steps, info="") if bar else None
    with bar or nullcontext():
        for epoch in range(start, epochs):
            gen = torch.Generator(device=device).manual_seed(key_entropy(recipe.seed, "cfm", epoch) % 2**63)
            perm = np.random.default_rng([recipe.seed, epoch, 1]).permutation(len(images))
            sums: dict[str, float] = {}
            t0 = time.perf_counter()
            for b in range(steps):
                idx = np.sort(perm[b * batch:(b + 1) * batch])
                ims = torch.as_tensor(images[idx], device=device)
                ms = torch.as_tensor(masks[idx], device=device)
                loss, parts = cfm.loss(ims, ms, epoch + b / steps, gen, target_backbone=ema.model.backbone)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(params, recipe.grad_clip)
                opt.step()
                sched.step()
                ema.update(cfm)
                for k, v in {"loss": loss.item(), **parts}.items():
                    sums[k] = sums.get(k, 0.0) + v
                if bar:
                    bar.update(job, advance=1, info=f"epoch {epoch + 1}/{epochs} loss {loss.item():.3f}")
            last = {k: v / steps for k, v in sums.items()}
            with log_path.open("a") as f:
                rate = steps * batch / (time.perf_counter() - t0)
                f.write(json.dumps({"epoch": epoch, **last, "samples_per_s": rate})
                        + "\n")
            meta = {"format": FORMAT, "config": dataclasses.asdict(config), "epochs": epoch + 1,
                    "epochs_planned": epochs, "dataset_hash": dataset_hash, "final_losses": last,
                    "fg_votes": {"coarse": ema.model.coarse.fg_votes.tolist(),
                                 "fine": ema.model.fine.fg_votes.tolist()}}
            atomic_save(ema.model.state_dict(), {"sfbench_cfm": json.dumps(meta)}, path)
            tensors, tmeta = state_tensors(cfm, ema, opt)
            tmeta.update(epoch=epoch + 1, sched_step=sched.last_epoch, ema_step=ema.step)
            atomic_save(tensors, {"train_state": json.dumps(tmeta)}, state_path)
    return path
