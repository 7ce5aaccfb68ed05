"""Checkpoints: one safetensors file (no pickle: a stranger's checkpoint cannot run code).

Tensors: the EMA weights (the evaluated ones). Header metadata ``sfbench``: JSON with the policy
name, its config, the normalisers and training metadata (dataset hash, epochs, final losses,
versions). Written atomically (temp file + rename).
"""
from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, safe_open, save_file

from robustbench_sf.errors import SfbenchError
from robustbench_sf.registry import POLICIES
from robustbench_sf.train.normalizer import MinMaxNormalizer
from robustbench_sf.util.config_check import check_model_size, check_values

FORMAT = "sfbench-policy-1"


def atomic_save(tensors: dict[str, torch.Tensor], metadata: dict[str, str], path: Path) -> None:
    from robustbench_sf.util.atomic import atomic_write

    tensors = {k: v.detach().contiguous().cpu() for k, v in tensors.items()}
    # disk full: one line, the old file intact, no .tmp left
    atomic_write(path, lambda tmp: save_file(tensors, str(tmp), metadata=metadata), errors=(SafetensorError,))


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
    try:
        meta = json.loads(raw)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise SfbenchError(f"{path}: checkpoint metadata is not JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise SfbenchError(f"{path}: checkpoint metadata must be a JSON object, got {type(meta).__name__}")
    if meta.get("format") != FORMAT:
        raise SfbenchError(f"{path}: checkpoint format {meta.get('format')!r}, expected {FORMAT!r}")
    return meta


def check_header(path: str | Path, expect: str | None = None):
    """The checkpoint's header validated without loading any weights: (policy class, config,
    action normaliser, state normaliser, meta). Every malformed field is a one-line error; the
    policy name resolves through the registry only (a header never makes sfbench import)."""
    meta = read_meta(path)
    name = meta.get("policy")
    if not isinstance(name, str):
        raise SfbenchError(f"{path}: checkpoint metadata names no policy")
    if expect is not None and name != expect:
        raise SfbenchError(f"{path} holds a '{name}' policy, not '{expect}'")
    cls = POLICIES.get(name)
    if not hasattr(cls, "config_cls"):
        raise SfbenchError(f"{path}: policy '{name}' is not trainable, a checkpoint cannot hold it")
    if not isinstance(meta.get("config"), dict):
        raise SfbenchError(f"{path}: checkpoint 'config' must be a JSON object")
    config = cls.config_cls(**check_values(cls.config_cls, meta["config"], str(path)))
    check_model_size(cls, config, str(path))
    norms = [_normaliser(meta.get(k), k, path) for k in ("action_norm", "state_norm")]
    if not isinstance(meta.get("train", {}), dict):
        raise SfbenchError(f"{path}: checkpoint 'train' must be a JSON object")
    return cls, config, norms[0], norms[1], meta


def load_policy(path: str | Path, expect: str | None = None, device: str = "cpu"):
    """Rebuild the policy saved at ``path``; ``expect`` = the policy name the caller wants."""
    cls, config, action_norm, state_norm, meta = check_header(path, expect)
    policy = cls(config, action_norm, state_norm, device=device)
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


def _normaliser(doc, key: str, path) -> MinMaxNormalizer:
    """A normaliser from header JSON: finite (7,) low/high vectors, or a one-line error."""
    import numpy as np

    try:
        norm = MinMaxNormalizer.from_json(doc)
        lo, hi = np.asarray(norm.low, dtype=np.float64), np.asarray(norm.high, dtype=np.float64)
        ok = lo.shape == hi.shape == (7,) and np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi >= lo)
    except Exception:  # noqa: BLE001  (anything malformed is the same one-line error)
        ok = False
    if not ok:
        raise SfbenchError(f"{path}: checkpoint '{key}' is not a normaliser (finite 7-vectors low, high)")
    return norm


def bytes_hash(data: bytes) -> str:
    """Short content hash (identifies a checkpoint in episode records)."""
    return hashlib.blake2b(data, digest_size=8).hexdigest()


def file_hash(path: str | Path) -> str:
    """``bytes_hash`` of a file's content; remembered per (path, size, mtime) for the life of the
    process, so planning a run again (every ``--until-decided`` round) does not re-read checkpoints."""
    st = Path(path).stat()  # an atomic replace is a new inode: the key changes even within one mtime tick
    return _file_hash(str(Path(path).resolve()), st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)


@functools.lru_cache(maxsize=256)
def _file_hash(path: str, inode: int, size: int, mtime_ns: int, ctime_ns: int) -> str:
    return bytes_hash(Path(path).read_bytes())
