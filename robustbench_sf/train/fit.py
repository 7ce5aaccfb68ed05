"""THE training loop: every trainable thing (policies, SlotFlow's CFM stage) goes through ``fit``.

AdamW + linear warm-up then cosine decay + EMA weights (``Recipe``), gradient clipping, one JSON
line per epoch in ``log_path`` (epoch, step, mean losses, lr, samples/s, and the machine and source
that ran the epoch: ``provenance``), and after every epoch two
atomic writes: the caller's deliverable (``save(epoch, losses, ema)``) and ``state_path`` (raw
weights, EMA, optimiser moments, counters). A killed run resumes at its last finished epoch, drops
the log lines of the epochs it redoes, and ends bit for bit where an uninterrupted run would.
"""
from __future__ import annotations

import json
import math
import sys
import time
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

import torch
from safetensors.torch import load_file, safe_open

from robustbench_sf.train.checkpoint import atomic_save
from robustbench_sf.train.ema import EMA
from robustbench_sf.util.progress import progress_bar


@dataclass(frozen=True)
class Recipe:
    """The paper's A.2 recipe: AdamW (lr 1e-4, weight decay 1e-6, betas 0.95/0.999), warm-up steps
    then cosine decay, EMA power 0.75, gradient norm clipped at 1, training seed 42."""
    lr: float = 1e-4
    weight_decay: float = 1e-6
    betas: tuple[float, float] = (0.95, 0.999)
    warmup_steps: int = 500
    batch_size: int = 32
    ema_power: float = 0.75
    grad_clip: float = 1.0
    seed: int = 42
    fused: bool = True
    """AdamW's fused kernel (one pass over every parameter per step; same update as the default
    multi-tensor kernel up to float rounding): ~15 % of a quick A2A step is the optimiser."""


def lr_lambda(warmup: int, total: int):
    def f(step: int) -> float:
        if step < warmup:
            return (step + 1) / warmup
        return 0.5 * (1 + math.cos(math.pi * min(1.0, (step - warmup) / max(1, total - warmup))))
    return f


def state_tensors(model, ema: EMA, opt) -> tuple[dict, dict]:
    tensors = {f"model.{k}": v for k, v in model.state_dict().items()}
    tensors.update({f"ema.{k}": v for k, v in ema.model.state_dict().items()})
    opt_sd = opt.state_dict()
    for pid, st in opt_sd["state"].items():
        for k, v in st.items():
            tensors[f"opt.{pid}.{k}"] = v if torch.is_tensor(v) else torch.tensor(v)
    return tensors, {"param_groups": opt_sd["param_groups"]}


def _state_meta(path: Path) -> dict | None:
    if not path.exists():
        return None
    with safe_open(str(path), framework="pt") as f:
        return json.loads(f.metadata()["train_state"])


def planned_for(meta: dict | None, epochs: int) -> bool:
    """Whether a training state was made for a run of ``epochs`` epochs. The cosine schedule spans
    the whole run, so a state planned for another length cannot be continued into the weights a
    straight run of ``epochs`` gives (a 4-epoch run extended to 10 is not a 10-epoch run). States
    written before the plan was recorded count as matching."""
    return meta is None or meta.get("epochs_planned", epochs) == epochs


def finished_epochs(path: Path, epochs: int | None = None) -> int:
    """Epochs a training-state file says are done (0 if there is none, or, with ``epochs``, if it
    was planned for a run of another length: that run starts over)."""
    meta = _state_meta(path)
    if meta is None or (epochs is not None and not planned_for(meta, epochs)):
        return 0
    return int(meta["epoch"])


def load_state(path: Path, model, ema: EMA, opt) -> dict:
    tensors = load_file(str(path))
    with safe_open(str(path), framework="pt") as f:
        meta = json.loads(f.metadata()["train_state"])
    model.load_state_dict({k[6:]: v for k, v in tensors.items() if k.startswith("model.")})
    ema.model.load_state_dict({k[4:]: v for k, v in tensors.items() if k.startswith("ema.")})
    state: dict = {}
    for k, v in tensors.items():
        if k.startswith("opt."):
            _, pid, name = k.split(".", 2)
            state.setdefault(int(pid), {})[name] = v
    opt.load_state_dict({"state": state, "param_groups": meta["param_groups"]})
    ema.step = meta["ema_step"]
    return meta


EpochLoss = Callable[[int], tuple[torch.Tensor, dict]]
"""batch index -> (loss to back-propagate, {name: float} parts to log)."""


def fit(model: torch.nn.Module, params: Iterable[torch.nn.Parameter], *, epochs: int, steps_per_epoch: int,
        batch_size: int, epoch_loss: Callable[[int, EMA], EpochLoss], save: Callable[[int, dict, EMA], None],
        state_path: Path, log_path: Path, recipe: Recipe, resume: bool = True, progress: bool = True,
        description: str = "train") -> EMA:
    """Train ``model`` (its ``params``) for ``epochs`` x ``steps_per_epoch`` optimiser steps.

    ``epoch_loss(epoch, ema)`` is called once at the start of each epoch (seed its randomness there)
    and returns the per-batch loss function (``ema`` for losses that read the averaged weights);
    ``save(epoch, mean_losses, ema)`` writes the deliverable
    after each epoch. Returns the EMA (its ``model`` holds the averaged weights)."""
    params = list(params)
    opt = torch.optim.AdamW(params, lr=recipe.lr, weight_decay=recipe.weight_decay, betas=recipe.betas,
                            fused=recipe.fused or None)
    schedule = lr_lambda(recipe.warmup_steps, epochs * steps_per_epoch)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, schedule)
    ema = EMA(model, power=recipe.ema_power)
    start = 0
    stored = _state_meta(state_path) if resume else None
    if not planned_for(stored, epochs):
        print(f"{state_path}: planned for {stored['epochs_planned']} epochs, not {epochs}; "
              "training from the start", file=sys.stderr)
        resume = False
    if resume and stored is not None:
        meta = load_state(state_path, model, ema, opt)
        start = meta["epoch"]
        sched = torch.optim.lr_scheduler.LambdaLR(opt, schedule, last_epoch=meta["sched_step"] - 1)
    elif log_path.exists():
        log_path.unlink()
    if start > 0 and log_path.exists():  # drop log lines of epochs that will be redone
        keep = [ln for ln in log_path.read_text().splitlines() if json.loads(ln)["epoch"] < start]
        log_path.write_text("".join(ln + "\n" for ln in keep))
    from robustbench_sf.util.provenance import machine, source_identity

    made_by = {"machine": machine(), "source": source_identity()}
    bar = progress_bar(progress, speed=True)
    job = bar.add_task(description, total=epochs * steps_per_epoch, completed=start * steps_per_epoch,
                       info="") if bar else None
    with bar or nullcontext():
        for epoch in range(start, epochs):
            loss_of = epoch_loss(epoch, ema)
            sums: dict[str, float] = {}
            t0 = time.perf_counter()
            for b in range(steps_per_epoch):
                loss, parts = loss_of(b)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(params, recipe.grad_clip)
                opt.step()
                sched.step()
                ema.update(model)
                value = loss.item()
                for k, v in {"loss": value, **parts}.items():
                    sums[k] = sums.get(k, 0.0) + v
                if bar:
                    bar.update(job, advance=1, info=f"epoch {epoch + 1}/{epochs} loss {value:.4f}")
            last = {k: v / steps_per_epoch for k, v in sums.items()}
            epoch_s = time.perf_counter() - t0
            rate = steps_per_epoch * batch_size / epoch_s
            with log_path.open("a") as f:
                f.write(json.dumps({"epoch": epoch, "step": (epoch + 1) * steps_per_epoch, **last,
                                    "lr": sched.get_last_lr()[0], "samples_per_s": rate, "epoch_s": epoch_s,
                                    **made_by}) + "\n")
            save(epoch, last, ema)
            tensors, meta = state_tensors(model, ema, opt)
            meta.update(epoch=epoch + 1, epochs_planned=epochs, sched_step=sched.last_epoch, ema_step=ema.step)
            atomic_save(tensors, {"train_state": json.dumps(meta)}, state_path)
    return ema
