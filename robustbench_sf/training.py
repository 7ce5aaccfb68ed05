"""The shared training loop for every trainable policy (paper A.2 recipe).

AdamW (lr 1e-4, weight decay 1e-6, betas 0.95/0.999), linear warm-up then cosine decay, EMA
weights (power 0.75) saved as the checkpoint, training seed 42, batch 32 (profile). After every
epoch two files are replaced atomically: the checkpoint (EMA weights + config + normalisers) and
``<name>.train.safetensors`` (raw weights, EMA, optimiser moments, epoch counter), so a killed run
resumes at its last finished epoch and ends exactly where an uninterrupted one would.
"""
from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, safe_open

from robustbench_sf.policies.nn.ema import EMA
from robustbench_sf.policies.nn.normalizer import MinMaxNormalizer
from robustbench_sf.checkpoint import atomic_save, save_policy
from robustbench_sf.data import DemoDataset, dataset_hash
from robustbench_sf.errors import SfbenchError
from robustbench_sf.profiles import get_profile
from robustbench_sf.progress import progress_bar
from robustbench_sf.registry import POLICIES
from robustbench_sf.seeding import key_entropy
from robustbench_sf.versions import software_versions


@dataclass(frozen=True)
class Recipe:
    lr: float = 1e-4
    weight_decay: float = 1e-6
    betas: tuple[float, float] = (0.95, 0.999)
    warmup_steps: int = 500
    batch_size: int = 32
    ema_power: float = 0.75
    grad_clip: float = 1.0
    seed: int = 42


def default_demo_dir(task: str, profile: str) -> Path:
    return Path("data/demos") / f"{task}_{profile}"


def default_checkpoint(task: str, policy: str, profile: str) -> Path:
    return Path("checkpoints") / task / f"{policy}_{profile}.safetensors"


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


def finished_epochs(path: Path) -> int:
    """Epochs a training-state file says are done (0 if there is none)."""
    if not path.exists():
        return 0
    with safe_open(str(path), framework="pt") as f:
        return int(json.loads(f.metadata()["train_state"])["epoch"])


def trainable_policies(ablations: bool = True) -> list[str]:
    """Names of the registered policies the shared training loop can train (without the ablation
    variants, class attribute ``ablation = True``, when ``ablations`` is False)."""
    return [name for name, cls in POLICIES.items()
            if hasattr(cls, "build_model") and (ablations or not getattr(cls, "ablation", False))]


def _config_json(cls, overrides: dict) -> dict:
    """The config a policy class would be built with, as the JSON a checkpoint header stores."""
    base = dataclasses.replace(cls.config_cls(), **cls.pinned_config)
    return json.loads(json.dumps(dataclasses.asdict(dataclasses.replace(base, **overrides))))


def _stored_config(path: Path) -> dict | None:
    from robustbench_sf.checkpoint import read_meta
    try:
        return read_meta(path).get("config")
    except SfbenchError:
        return None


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


def train_policy(policy_name: str, task: str, profile: str = "quick", epochs: int | None = None,
                 device: str = "cpu", out: str | Path | None = None, data: str | Path | None = None,
                 recipe: Recipe | None = None, progress: bool = True, resume: bool = True,
                 **config_overrides) -> Path:
    """Train ``policy_name`` on ``task``'s demos (generated if missing); returns the checkpoint path."""
    prof = get_profile(profile)
    cls = POLICIES.get(policy_name, allow_import=True)
    if not hasattr(cls, "build_model"):
        raise SfbenchError(f"policy '{policy_name}' is not trainable")
    recipe = recipe or Recipe(warmup_steps=prof.warmup_steps, batch_size=prof.batch_size)
    epochs = prof.epochs if epochs is None else epochs
    if epochs <= 0:
        raise SfbenchError(f"--epochs must be positive, got {epochs}")
    if device == "cuda" and not torch.cuda.is_available():
        raise SfbenchError("--device cuda but no CUDA device is available")
    if data is not None and Path(data).exists() and not (Path(data) / "meta.json").exists():
        raise SfbenchError(f"--data {data} exists but is not a demo dataset (no meta.json); make one with "
                           f"`sfbench demos --task {task} --out NEW_DIR`")  # a new path is generated
    data = Path(data) if data else default_demo_dir(task, profile)
    if not (data / "meta.json").exists():
        from robustbench_sf.demos import generate_demos
        generate_demos(task, prof.n_demos, data, image_size=prof.image_size, progress=progress)
    out = Path(out) if out else default_checkpoint(task, policy_name, profile)
    state_path = out.with_name(out.stem + ".train.safetensors")
    log_path = out.with_name(out.stem + ".log.jsonl")
    overrides = {**prof.policy_overrides(cls), **config_overrides}
    if out.exists() and _stored_config(out) not in (None, _config_json(cls, overrides)):
        if log_path.exists():  # a changed config (--set, profile, variant) trains a new checkpoint
            log_path.unlink()
        state_path.unlink(missing_ok=True)
        resume = True
        print(f"{out}: its config differs from the one asked for; training a new checkpoint", file=sys.stderr)
    elif resume and out.exists() and finished_epochs(state_path) >= epochs:
        return out  # nothing left to train: do not even load the dataset
    torch.manual_seed(recipe.seed)
    policy = cls(device=device, **overrides)
    c = policy.config
    ds = DemoDataset(data, c.n_obs_steps, c.history_steps, c.horizon)
    if ds.meta["task"] != task:
        raise SfbenchError(f"{data} holds {ds.meta['task']} demos, not {task}")
    policy.action_norm = MinMaxNormalizer.fit(ds.actions)
    policy.state_norm = MinMaxNormalizer.fit(ds.states)
    out.parent.mkdir(parents=True, exist_ok=True)
    dhash = dataset_hash(data)
    prepare = getattr(policy, "prepare_training", None)
    if prepare is not None:  # a policy's own stage before the shared loop (SlotFlow: CFM distillation)
        prepare(ds, out=out, profile=prof, recipe=recipe, progress=progress, dataset_hash=dhash)
    model = policy.model.train()
    opt = torch.optim.AdamW(model.parameters(), lr=recipe.lr, weight_decay=recipe.weight_decay, betas=recipe.betas)
    batch = min(recipe.batch_size, len(ds))
    steps_per_epoch = len(ds) // batch
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lr_lambda(recipe.warmup_steps, epochs * steps_per_epoch))
    ema = EMA(model, power=recipe.ema_power)
    start = 0
    if resume and state_path.exists():
        meta = load_state(state_path, model, ema, opt)
        start = meta["epoch"]
        sched = torch.optim.lr_scheduler.LambdaLR(opt, lr_lambda(recipe.warmup_steps, epochs * steps_per_epoch),
                                                  last_epoch=meta["sched_step"] - 1)
    elif log_path.exists():
        log_path.unlink()
    if start > 0 and log_path.exists():  # drop log lines of epochs that will be redone
        keep = [ln for ln in log_path.read_text().splitlines() if json.loads(ln)["epoch"] < start]
        log_path.write_text("".join(ln + "\n" for ln in keep))
    bar = progress_bar(progress, speed=True)
    job = bar.add_task(f"train {policy_name} on {task}", total=epochs * steps_per_epoch,
                       completed=start * steps_per_epoch, info="") if bar else None
    last: dict = {}
    with bar or nullcontext():
        for epoch in range(start, epochs):
            torch.manual_seed(key_entropy(recipe.seed, "epoch", epoch) % 2**63)
            perm = np.random.default_rng([recipe.seed, epoch]).permutation(len(ds))
            sums: dict[str, float] = {}
            t0 = time.perf_counter()
            for b in range(steps_per_epoch):
                tensors = policy.to_batch(ds.batch(perm[b * batch:(b + 1) * batch]))
                loss, parts = model.loss(tensors)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(model.parameters(), recipe.grad_clip)
                opt.step()
                sched.step()
                ema.update(model)
                value = loss.item()
                for k, v in {"loss": value, **parts}.items():
                    sums[k] = sums.get(k, 0.0) + v
                if bar:
                    bar.update(job, advance=1, info=f"epoch {epoch + 1}/{epochs} loss {value:.4f}")
            last = {k: v / steps_per_epoch for k, v in sums.items()}
            rate = steps_per_epoch * batch / (time.perf_counter() - t0)
            with log_path.open("a") as f:
                f.write(json.dumps({"epoch": epoch, "step": (epoch + 1) * steps_per_epoch, **last,
                                    "lr": sched.get_last_lr()[0], "samples_per_s": rate}) + "\n")
            train_meta = {"task": task, "profile": profile, "dataset": str(data), "dataset_hash": dhash,
                          "image_size": ds.meta["image_size"],
                          "epochs": epoch + 1, "epochs_planned": epochs, "final_losses": last,
                          "recipe": recipe.__dict__, "versions": software_versions()}
            save_policy(policy, out, state_dict=ema.model.state_dict(), train_meta=train_meta)
            tensors, meta = state_tensors(model, ema, opt)
            meta.update(epoch=epoch + 1, sched_step=sched.last_epoch, ema_step=ema.step)
            atomic_save(tensors, {"train_state": json.dumps(meta)}, state_path)
    model.eval()
    return out


def plot_losses(log_path: str | Path, png: str | Path) -> Path:
    """Loss curves (every logged loss term per epoch, log scale) to a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [json.loads(ln) for ln in Path(log_path).read_text().splitlines()]
    keys = [k for k in rows[0] if k not in ("epoch", "step", "lr", "samples_per_s")]
    fig, ax = plt.subplots(figsize=(6, 4))
    for k in keys:
        ax.plot([r["epoch"] + 1 for r in rows], [r[k] for r in rows], label=k)
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("loss")
    ax.legend()
    ax.set_title(Path(log_path).stem.replace(".log", ""))
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)
    return Path(png)
