"""Checkpoints: one safetensors file (no pickle: a stranger's checkpoint cannot run code).

Tensors: the EMA weights (the evaluated ones). Header metadata ``sfbench``: JSON with the policy
name, its config, the normalisers and training metadata (dataset hash, epochs, final losses,
versions). Written atomically (temp file + rename).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, safe_open, save_file

from robustbench_sf.policies.nn.normalizer import MinMaxNormalizer
from robustbench_sf.errors import SfbenchError
from robustbench_sf.registry import POLICIES

FORMAT = "sfbench-policy-1"


def atomic_save(tensors: dict[str, torch.Tensor], metadata: dict[str, str], path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    save_file({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, str(tmp), metadata=metadata)
    os.replace(tmp, path)


def save_policy(policy, path: str | Path, state_dict: dict | None = None, train_meta: dict | None = None) -> Path:
    """Save ``policy`` (or ``state_dict`` in its place, e.g. EMA weights) with its config."""
    path = Path(path)
    meta = {"format": FORMAT, "policy": policy.name, "config": dataclasses.asdict(policy.config),
            "action_norm": policy.action_norm.to_json(), "state_norm": policy.state_norm.to_json(),
            "train": train_meta or {}}
    atomic_save(state_dict or policy.model.state_dict(), {"sfbench": json.dumps(meta)}, path)
    return path


def read_meta(path: str | Path) -> dict:
    path = Path(path)
    if not path.exists():
        raise SfbenchError(f"no checkpoint at {path}")
    try:
        with safe_open(str(path), framework="pt") as f:
            raw = (f.metadata() or {}).get("sfbench")
    except (SafetensorError, OSError, ValueError) as exc:
        raise SfbenchError(f"{path}: not a readable safetensors checkpoint ({exc})") from exc
    if raw is None:
        raise SfbenchError(f"{path}: safetensors file without sfbench metadata (not an sfbench checkpoint)")
    meta = json.loads(raw)
    if meta.get("format") != FORMAT:
        raise SfbenchError(f"{path}: checkpoint format {meta.get('format')!r}, expected {FORMAT!r}")
    return meta


def load_policy(path: str | Path, expect: str | None = None, device: str = "cpu"):
    """Rebuild the policy saved at ``path``; ``expect`` = the policy name the caller wants."""
    meta = read_meta(path)
    if expect is not None and meta["policy"] != expect:
        raise SfbenchError(f"{path} holds a '{meta['policy']}' policy, not '{expect}'")
    cls = POLICIES.get(meta["policy"])
    config = cls.config_cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in meta["config"].items()})
    policy = cls(config, MinMaxNormalizer.from_json(meta["action_norm"]),
                 MinMaxNormalizer.from_json(meta["state_norm"]), device=device)
    state = load_file(str(path))
    expected = policy.model.state_dict()
    missing, extra = set(expected) - set(state), set(state) - set(expected)
    if missing or extra:
        raise SfbenchError(f"{path}: weights do not match '{meta['policy']}' (missing {sorted(missing)[:3]}, "
                           f"unexpected {sorted(extra)[:3]})")
    for k, v in state.items():
        if v.shape != expected[k].shape:
            raise SfbenchError(f"{path}: '{k}' has shape {tuple(v.shape)}, the model expects "
                               f"{tuple(expected[k].shape)}")
    policy.model.load_state_dict(state)
    policy.model.eval()
    policy.train_meta = meta.get("train", {})
    return policy


def file_hash(path: str | Path) -> str:
    """Short content hash (identifies a checkpoint in episode records)."""
    return hashlib.blake2b(Path(path).read_bytes(), digest_size=8).hexdigest()
