"""Demonstration datasets on disk, and the training windows read from them.

Layout of a dataset directory:
    meta.json      task name and config, image size, dims, seeds, episode table, versions
    steps.parquet  one row per control step: episode, t, state (7 float32), action (7 float32),
                   object_poses (flat float32), image (PNG bytes, lossless), target_mask (packbits),
                   sim_state (MuJoCo physics state, float64; absent in older datasets)
A window at (episode, t) holds the n_obs_steps observations ending at t, the T_h executed actions
before t, and the T_p actions from t (see ``DemoDataset.window``). Episode starts are padded with
the first observation and with "hold" actions (the initial eef position, rotation and gripper at the
mid-range of the training actions, exactly what the runner pads with); ends with the last action.
"""
from __future__ import annotations

import hashlib
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from PIL import Image

from robustbench_sf.api import hold_action
from robustbench_sf.errors import SfbenchError
from robustbench_sf.util.atomic import atomic_dir

FORMAT_VERSION = 1


def encode_png(image: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


def decode_png(data: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


@dataclass
class Episode:
    """One recorded episode: arrays over its T steps."""

    images: np.ndarray  #: (T, H, W, 3) uint8
    states: np.ndarray  #: (T, 7) float32
    actions: np.ndarray  #: (T, 7) float32, executed at each step
    masks: np.ndarray  #: (T, H, W) bool
    object_poses: np.ndarray  #: (T, n_objects * 7) float32
    seed: int = 0
    sim_states: np.ndarray | None = None
    """(T, S) float64 MuJoCo physics state at each observation (``SfEnv.sim_state``), for
    ``sfbench replay``; None in datasets written before it was recorded."""

    def __len__(self) -> int:
        return len(self.actions)


DATASET_FILES = ("steps.parquet", "meta.json")


def check_dataset_target(path: str | Path) -> None:
    """One-line refusal to write a dataset over ``path`` unless it is absent, an empty directory
    or an sfbench dataset: sfbench never deletes what it did not write."""
    path = Path(path)
    if not path.exists():
        return
    if not path.is_dir():
        raise SfbenchError(f"--out {path} is a file, not a dataset directory")
    others = sorted(p.name for p in path.iterdir() if p.name not in DATASET_FILES)
    if others:
        raise SfbenchError(f"--out {path} holds files sfbench did not write ({', '.join(others[:3])}); "
                           f"choose an empty or new directory")
    meta = path / "meta.json"
    try:
        ours = meta.exists() and "format_version" in json.loads(meta.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError, OSError, TypeError, RecursionError):
        ours = False
    if any((path / n).exists() for n in DATASET_FILES) and not ours:
        raise SfbenchError(f"--out {path} is not an sfbench dataset (its meta.json is not ours); "
                           f"choose an empty or new directory")


def write_dataset(path: str | Path, episodes: Iterable[Episode], meta: dict) -> Path:
    """Write episodes + meta atomically (``atomic_dir``: a temp dir, then rename). Returns the dataset
    path. A full disk is a one-line error; the temp dir is removed and an old dataset stays intact."""
    path = Path(path)
    check_dataset_target(path)
    return atomic_dir(path, lambda tmp: _write_dataset(tmp, episodes, meta), _remove_dataset, "the dataset")


def _write_dataset(tmp: Path, episodes: Iterable[Episode], meta: dict) -> None:
    cols: dict[str, list] = {k: [] for k in ("episode", "t", "state", "action", "object_poses", "image",
                                             "target_mask")}
    table = []
    offset = 0
    for idx, ep in enumerate(episodes):
        n = len(ep)
        cols["episode"] += [idx] * n
        cols["t"] += list(range(n))
        cols["state"] += list(ep.states.astype(np.float32))
        cols["action"] += list(ep.actions.astype(np.float32))
        cols["object_poses"] += list(ep.object_poses.astype(np.float32))
        cols["image"] += [encode_png(im) for im in ep.images]
        cols["target_mask"] += [np.packbits(m).tobytes() for m in ep.masks]
        if ep.sim_states is not None:
            cols.setdefault("sim_state", []).extend(ep.sim_states.astype(np.float64))
        table.append({"index": idx, "seed": int(ep.seed), "length": n, "offset": offset})
        offset += n
    arrays = {
        "episode": pa.array(cols["episode"], pa.int32()),
        "t": pa.array(cols["t"], pa.int32()),
        "state": pa.array(cols["state"], pa.list_(pa.float32())),
        "action": pa.array(cols["action"], pa.list_(pa.float32())),
        "object_poses": pa.array(cols["object_poses"], pa.list_(pa.float32())),
        "image": pa.array(cols["image"], pa.binary()),
        "target_mask": pa.array(cols["target_mask"], pa.binary()),
    }
    if offset and len(cols.get("sim_state", [])) == offset:  # every episode has them
        arrays["sim_state"] = pa.array(cols["sim_state"], pa.list_(pa.float64()))
    pq.write_table(pa.table(arrays), tmp / "steps.parquet", compression="zstd")
    meta = {**meta, "format_version": FORMAT_VERSION, "episodes": table, "n_steps": offset,
            "digests": column_digests(tmp)}
    (tmp / "meta.json").write_text(json.dumps(meta, indent=1))


def _remove_dataset(path: Path) -> None:
    for name in ("steps.parquet", "meta.json"):
        (path / name).unlink(missing_ok=True)
    path.rmdir()


VOLATILE_META = ("seconds", "recorded_on", "digests")
"""meta.json fields that say how long the recording took and on which CPU, not what was recorded:
left out of the hash (the wall time made every regeneration of the same demos, and every checkpoint
trained on them, hash differently: found when a retrained SlotFlow acted identically on all 60
reference episodes). ``recorded_on`` ({cpu, blas, renderer}) is said because the expert's
trajectories follow numpy's OpenBLAS kernels (``provenance.blas_core``): push_cube's demos hash
5a92c331 here (Cooperlake kernels) and aa439390 under ``OPENBLAS_CORETYPE=Haswell``, as on the
machine that recorded the shipped rows' demos. ``digests`` (``column_digests``) are derived from
the steps, which the hash covers already."""


def column_digests(path: str | Path) -> dict[str, str]:
    """{column: 16-hex blake2b of its values}, of a dataset's steps: images as decoded RGB pixels
    (not PNG bytes), masks as stored (packed bits), numbers as little-endian. Unlike the
    dataset hash (of the parquet file's bytes) it does not depend on the encoder (pyarrow, zlib,
    Pillow versions), and it says which part of two demo sets differs."""
    table = pq.read_table(Path(path) / "steps.parquet")
    out = {}
    for name in table.column_names:
        h = hashlib.blake2b(digest_size=8)
        col = table.column(name)
        if name == "image":
            for png in col.to_pylist():
                h.update(np.ascontiguousarray(decode_png(png)).tobytes())
        elif pa.types.is_binary(col.type):
            for b in col.to_pylist():
                h.update(len(b).to_bytes(4, "little") + b)
        else:  # numbers, or lists of numbers (their lengths first)
            if pa.types.is_list(col.type):
                col = col.combine_chunks()
                h.update(np.asarray(col.value_lengths(), "<i4").tobytes())
                col = col.flatten()
            values = np.asarray(col)
            h.update(values.astype(values.dtype.newbyteorder("<")).tobytes())
        out[name] = h.hexdigest()
    return out


def dataset_hash(path: str | Path) -> str:
    """Short content hash of a dataset (steps + meta without ``VOLATILE_META``), for checkpoint
    metadata: the same demos regenerated anywhere hash the same."""
    h = hashlib.blake2b(digest_size=8)
    meta = json.loads((Path(path) / "meta.json").read_text())
    h.update(json.dumps({k: v for k, v in meta.items() if k not in VOLATILE_META}, sort_keys=True).encode())
    h.update((Path(path) / "steps.parquet").read_bytes())
    return h.hexdigest()


class DemoDataset:
    """Reads a dataset written by ``write_dataset``; images are decoded once, on load."""

    def __init__(self, path: str | Path, n_obs_steps: int = 8, history: int = 8, horizon: int = 8):
        path = Path(path)
        try:
            self.meta = json.loads((path / "meta.json").read_text())
            table = pq.read_table(path / "steps.parquet")
        except FileNotFoundError as exc:
            raise SfbenchError(f"no demo dataset at {path} (missing {Path(exc.filename).name})") from exc
        except (json.JSONDecodeError, UnicodeDecodeError, pa.ArrowInvalid, OSError, RecursionError) as exc:
            raise SfbenchError(f"corrupt demo dataset at {path}: {exc}") from exc
        if not isinstance(self.meta, dict) or self.meta.get("format_version") != FORMAT_VERSION:
            version = self.meta.get("format_version") if isinstance(self.meta, dict) else None
            raise SfbenchError(f"{path}: dataset format {version} != {FORMAT_VERSION}")
        try:
            self._load(table)
        except KeyError as exc:
            raise SfbenchError(f"corrupt demo dataset at {path}: missing {exc}") from None
        except (ValueError, TypeError, OSError, pa.ArrowException) as exc:  # PIL's errors are OSError/ValueError
            raise SfbenchError(f"corrupt demo dataset at {path}: {type(exc).__name__}: {exc}") from None
        self.n_obs_steps, self.history, self.horizon = n_obs_steps, history, horizon

    def _load(self, table) -> None:
        size = self.meta["image_size"]
        self.episode_ids = table.column("episode").to_numpy()
        self.states = np.stack(table.column("state").to_numpy(zero_copy_only=False)).astype(np.float32)
        self.actions = np.stack(table.column("action").to_numpy(zero_copy_only=False)).astype(np.float32)
        self.object_poses = np.stack(table.column("object_poses").to_numpy(zero_copy_only=False))
        self.images = np.stack([decode_png(b) for b in table.column("image").to_pylist()])
        self.masks = np.stack([np.unpackbits(np.frombuffer(b, np.uint8), count=size * size).reshape(size, size)
                               for b in table.column("target_mask").to_pylist()]).astype(bool)
        self.sim_states = (np.stack(table.column("sim_state").to_numpy(zero_copy_only=False))
                           if "sim_state" in table.column_names else None)
        self.episodes = self.meta["episodes"]
        for e in self.episodes if isinstance(self.episodes, list) else [None]:
            if not isinstance(e, dict) or not all(isinstance(e.get(k), int) and not isinstance(e.get(k), bool)
                                                  for k in ("index", "seed", "length", "offset")):
                raise ValueError(f"meta.json episode entry {e!r} needs integer index, seed, length and offset")
        self.action_center = (self.actions.min(axis=0) + self.actions.max(axis=0)) / 2
        """(7,) mid-range of the actions: the history padding (= the fitted normaliser's centre)."""

    def __len__(self) -> int:
        """Number of training windows (one per recorded step)."""
        return len(self.actions)

    def episode(self, index: int) -> Episode:
        e = self.episodes[index]
        s = slice(e["offset"], e["offset"] + e["length"])
        return Episode(self.images[s], self.states[s], self.actions[s], self.masks[s], self.object_poses[s],
                       e["seed"], None if self.sim_states is None else self.sim_states[s])

    def batch(self, indices) -> dict[str, np.ndarray]:
        """Windows at ``indices`` stacked along a new leading batch axis."""
        windows = [self.window(int(i)) for i in indices]
        return {k: np.stack([w[k] for w in windows]) for k in windows[0]}

    def window(self, i: int) -> dict[str, np.ndarray]:
        """Training window at global step ``i``:
        images (n_obs, H, W, 3) uint8, states (n_obs, 7), masks (n_obs, H, W) bool,
        history (T_h, 7) executed actions before t, future (T_p, 7) actions from t,
        obs_index (n_obs,) the global step index of each observation frame."""
        e = self.episodes[int(self.episode_ids[i])]
        start, end = e["offset"], e["offset"] + e["length"]
        obs_idx = np.clip(np.arange(i - self.n_obs_steps + 1, i + 1), start, None)
        fut_idx = np.clip(np.arange(i, i + self.horizon), None, end - 1)
        hist_idx = np.arange(i - self.history, i)
        hold = hold_action(self.states[start], self.action_center)
        history = np.where((hist_idx >= start)[:, None], self.actions[np.clip(hist_idx, start, None)], hold)
        return {"images": self.images[obs_idx], "states": self.states[obs_idx], "masks": self.masks[obs_idx],
                "history": history.astype(np.float32), "future": self.actions[fut_idx], "obs_index": obs_idx}
