"""Training a policy on a task's demos: dataset, normalisers, the policy's own stage, then the one
loop (``robustbench_sf.train.fit``, paper A.2 recipe). After every epoch the checkpoint (EMA weights +
config + normalisers) and ``<name>.train.safetensors`` (raw weights, EMA, optimiser moments,
epoch counter) are replaced atomically, so a killed run resumes at its last finished epoch and
ends exactly where an uninterrupted one would.
"""
from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import torch

from robustbench_sf.api import kind_of
from robustbench_sf.errors import SfbenchError
from robustbench_sf.protocol.profiles import get_profile
from robustbench_sf.registry import POLICIES
from robustbench_sf.rollout.seeding import key_entropy
from robustbench_sf.train.checkpoint import save_policy
from robustbench_sf.train.data import DemoDataset, dataset_hash
from robustbench_sf.train.fit import Recipe, finished_epochs, fit, load_state, lr_lambda, state_tensors  # noqa: F401
from robustbench_sf.train.normalizer import MinMaxNormalizer
from robustbench_sf.util.versions import software_versions


def default_demo_dir(task: str, profile: str) -> Path:
    """``data/demos/<task>_<profile>``, with ``_n<count>`` where the profile gives the task its own
    demo count and ``_<condition>`` where the protocol records its demos under a condition (so a
    dataset of the profile's general count, or of unperturbed demos, is never taken for it)."""
    prof = get_profile(profile)
    n = prof.demos_for(task)
    name = f"{task}_{profile}" if n == prof.n_demos else f"{task}_{profile}_n{n}"
    condition = prof.demo_condition_for(task)
    return Path("data/demos") / (name if condition is None else f"{name}_{condition}")


def make_default_demos(task: str, profile: str, progress: bool = True, workers: int = 1,
                       data: str | Path | None = None) -> Path:
    """The profile's demo set for ``task`` (its count, image size and the protocol's demo condition)
    at ``data`` (default: ``default_demo_dir``), recorded if it is not there yet. Returns its directory."""
    data = Path(data) if data is not None else default_demo_dir(task, profile)
    if not (data / "meta.json").exists():
        from robustbench_sf.protocol.definition import current
        from robustbench_sf.train.demos import generate_demos

        prof = get_profile(profile)
        generate_demos(task, prof.demos_for(task), data, image_size=prof.image_size, progress=progress,
                       workers=workers, condition=prof.demo_condition_for(task),
                       conditions_file=current().conditions_file)
    return data


def default_checkpoint(task: str, policy: str, profile: str) -> Path:
    """``checkpoints/<task>/<policy>_<profile>.safetensors``, with ``_<protocol>`` under any protocol
    but sfbench's default one: a protocol that trains on other demos or for other epochs gets its
    own checkpoints and never retrains (or extends) another protocol's."""
    from robustbench_sf.protocol.definition import protocol_tag

    return Path("checkpoints") / task / f"{policy}_{profile}{protocol_tag()}.safetensors"


def checkpoint_path(name: str, task: str, profile: str, checkpoint: str | Path | None = None,
                    allow_partial: bool = False) -> Path | None:
    """The checkpoint a policy is evaluated from (None for policies that need none)."""
    from robustbench_sf.errors import SfbenchError
    from robustbench_sf.registry import POLICIES

    cls = POLICIES.get(name, allow_import=True)  # spec policies are names the user typed
    if not kind_of(cls).trainable:  # foreign adapters load their own checkpoint format, if any
        if checkpoint and not Path(checkpoint).exists():
            raise SfbenchError(f"no checkpoint for '{name}' at {checkpoint}")
        if checkpoint and not hasattr(cls, "from_checkpoint"):
            raise SfbenchError(f"policy '{name}' takes no checkpoint (it has no from_checkpoint)")
        return Path(checkpoint) if checkpoint else None
    path = Path(checkpoint) if checkpoint else default_checkpoint(task, name, profile)
    if not path.exists():
        raise SfbenchError(f"no checkpoint for '{name}' on {task} ({path}); train it with: "
                           f"sfbench train --task {task} --policy {name} --profile {profile}")
    check_trained_for(path, name, task, profile, allow_partial)
    return path


def check_trained_for(path: Path, name: str, task: str, profile: str, allow_partial: bool = False) -> None:
    """One-line refusal for a checkpoint trained on another task, or left half-trained by a killed
    ``sfbench train`` (unless ``allow_partial``)."""
    from robustbench_sf.errors import SfbenchError
    from robustbench_sf.train.checkpoint import check_header

    train = check_header(path, name)[4].get("train", {})
    if train.get("task") not in (None, task):
        raise SfbenchError(f"{path} was trained on {train['task']}, not {task}")
    done, planned = train.get("epochs"), train.get("epochs_planned")
    if not allow_partial and done is not None and planned is not None and done < planned:
        raise SfbenchError(f"{path} is half-trained ({done}/{planned} epochs); finish it with: sfbench train "
                           f"--task {task} --policy {name} --profile {profile} (or pass --allow-partial)")


def trainable_policies(ablations: bool = True) -> list[str]:
    """Names of the registered policies the shared training loop can train (without the ablation
    variants, class attribute ``ablation = True``, when ``ablations`` is False)."""
    return [name for name, cls in POLICIES.items()
            if kind_of(cls).trainable and (ablations or not kind_of(cls).ablation)]


def protocol_policies() -> list[str]:
    """What ``reproduce`` trains and runs by default: the current protocol's policies."""
    from robustbench_sf.protocol.definition import current

    return list(current().policies)


def _config_json(cls, overrides: dict) -> dict:
    """The config a policy class would be built with, as the JSON a checkpoint header stores."""
    base = dataclasses.replace(cls.config_cls(), **cls.pinned_config)
    return json.loads(json.dumps(dataclasses.asdict(dataclasses.replace(base, **overrides))))


def config_matches(path: Path, cls, overrides: dict) -> bool:
    """Whether the checkpoint at ``path`` holds the config ``cls`` with ``overrides`` would be built
    with (fields added to the config since, at their defaults, are no change); no config: True."""
    stored = _stored_config(path)
    return stored is None or {**_config_json(cls, {}), **stored} == _config_json(cls, overrides)


def epochs_left(out: Path, cls, overrides: dict, epochs: int) -> int:
    """Epochs ``train_policy`` would still run for checkpoint ``out``: all of them when there is
    none, when it holds another config, or when its training state was planned for another length;
    otherwise those its state has not finished."""
    if not out.exists() or not config_matches(out, cls, overrides):
        return epochs
    return max(0, epochs - finished_epochs(out.with_name(out.stem + ".train.safetensors"), epochs))


def trained_on(path: Path) -> str | None:
    """The demo set's content hash a checkpoint's header names (None: not recorded)."""
    from robustbench_sf.train.checkpoint import read_meta
    try:
        return (read_meta(path).get("train") or {}).get("dataset_hash")
    except SfbenchError:
        return None


def _stored_config(path: Path) -> dict | None:
    from robustbench_sf.train.checkpoint import read_meta
    try:
        return read_meta(path).get("config")
    except SfbenchError:
        return None


def train_policy(policy_name: str, task: str, profile: str = "quick", epochs: int | None = None,
                 device: str = "cpu", out: str | Path | None = None, data: str | Path | None = None,
                 recipe: Recipe | None = None, progress: bool = True, resume: bool = True,
                 **config_overrides) -> Path:
    """Train ``policy_name`` on ``task``'s demos (generated if missing); returns the checkpoint path."""
    prof = get_profile(profile)
    cls = POLICIES.get(policy_name, allow_import=True)
    if not kind_of(cls).trainable:
        raise SfbenchError(f"policy '{policy_name}' is not trainable")
    recipe = recipe or Recipe(warmup_steps=prof.warmup_steps, batch_size=prof.batch_size)
    epochs = prof.epochs_for(policy_name) if epochs is None else epochs
    if epochs <= 0:
        raise SfbenchError(f"--epochs must be positive, got {epochs}")
    if device == "cuda" and not torch.cuda.is_available():
        raise SfbenchError("--device cuda but no CUDA device is available")
    if data is not None and Path(data).exists() and not (Path(data) / "meta.json").exists():
        raise SfbenchError(f"--data {data} exists but is not a demo dataset (no meta.json); make one with "
                           f"`sfbench demos --task {task} --out NEW_DIR`")  # a new path is generated
    data = make_default_demos(task, profile, progress=progress, data=data)
    out = Path(out) if out else default_checkpoint(task, policy_name, profile)
    state_path = out.with_name(out.stem + ".train.safetensors")
    log_path = out.with_name(out.stem + ".log.jsonl")
    overrides = {**prof.policy_overrides(cls), **config_overrides}
    dhash = dataset_hash(data)
    if out.exists() and (not config_matches(out, cls, overrides) or trained_on(out) not in (None, dhash)):
        if log_path.exists():  # a changed config (--set, profile, variant) trains a new checkpoint
            log_path.unlink()
        state_path.unlink(missing_ok=True)
        resume = True
        print(f"{out}: its config or its demo set differs from the one asked for; training a new checkpoint",
              file=sys.stderr)
    elif resume and epochs_left(out, cls, overrides, epochs) == 0:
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
    prepare = getattr(policy, "prepare_training", None)
    if prepare is not None:  # a policy's own stage before the shared loop (SlotFlow: CFM distillation)
        prepare(ds, out=out, profile=prof, recipe=recipe, progress=progress, dataset_hash=dhash)
    model = policy.model.train()
    batch = min(recipe.batch_size, len(ds))
    steps_per_epoch = len(ds) // batch

    def epoch_loss(epoch: int, ema):
        torch.manual_seed(key_entropy(recipe.seed, "epoch", epoch) % 2**63)
        perm = np.random.default_rng([recipe.seed, epoch]).permutation(len(ds))
        return lambda b: model.loss(policy.train_batch(ds.batch(perm[b * batch:(b + 1) * batch])))

    def save(epoch: int, last: dict, ema) -> None:
        train_meta = {"task": task, "profile": profile, "dataset": str(data), "dataset_hash": dhash,
                      "image_size": ds.meta["image_size"],
                      "epochs": epoch + 1, "epochs_planned": epochs, "final_losses": last,
                      "recipe": recipe.__dict__, "versions": software_versions()}
        save_policy(policy, out, state_dict=ema.model.state_dict(), train_meta=train_meta)

    fit(model, model.parameters(), epochs=epochs, steps_per_epoch=steps_per_epoch, batch_size=batch,
        epoch_loss=epoch_loss, save=save, state_path=state_path, log_path=log_path, recipe=recipe, resume=resume,
        progress=progress, description=f"train {policy_name} on {task}")
    model.eval()
    return out


def plot_losses(log_path: str | Path, png: str | Path) -> Path:
    """Loss curves (every logged loss term per epoch, log scale) to a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [json.loads(ln) for ln in Path(log_path).read_text().splitlines()]
    keys = [k for k, v in rows[0].items()  # the loss terms: not counters, rates, times or provenance
            if k not in ("epoch", "step", "lr", "samples_per_s", "epoch_s") and isinstance(v, (int, float))]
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
