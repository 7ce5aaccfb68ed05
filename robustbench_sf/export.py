"""Demo datasets out to the formats other tools read.

robomimic hdf5 (``export_robomimic``), the layout robomimic's ``SequenceDataset`` and robosuite
users' loaders expect::

    data/                          attrs: total (steps), env_args (JSON: env_name, type, env_kwargs)
      demo_<i>/                    attrs: num_samples, seed
        obs/agentview_image        (T, H, W, 3) uint8, the policy camera
        obs/robot0_eef_pos         (T, 3) float32, metres (world frame)
        obs/robot0_eef_rot         (T, 3) float32, axis-angle radians (sfbench's state convention)
        obs/robot0_gripper         (T, 1) float32, -1 open .. +1 closed
        obs/object                 (T, n_objects * 7) float32, positions (m) + quaternions (w, x, y, z)
        obs/target_mask            (T, H, W) uint8, 1 on the target object
        actions                    (T, 7) float32, absolute eef targets: position, axis-angle, gripper
        rewards, dones             (T,) float32 / uint8: 1 on the last step (every demo succeeds)
    mask/train, mask/valid         demo names, a 90 / 10 split in episode order

        states                     (T, S) float64, the MuJoCo physics state (mj_getState, mjSTATE_FULLPHYSICS)
                                   each observation was rendered from; only for demos that recorded it
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from robustbench_sf.data import DemoDataset
from robustbench_sf.errors import SfbenchError

FORMATS = ("robomimic", "lerobot")


def export_robomimic(data: str | Path, out: str | Path) -> Path:
    import h5py

    ds = DemoDataset(data)
    out = Path(out)
    if out.exists():
        raise SfbenchError(f"{out} exists; export to a new file")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    names = []
    with h5py.File(tmp, "w") as f:
        grp = f.create_group("data")
        total = 0
        for i in range(len(ds.episodes)):
            ep = ds.episode(i)
            name = f"demo_{i}"
            names.append(name)
            d = grp.create_group(name)
            d.attrs["num_samples"] = len(ep)
            d.attrs["seed"] = int(ep.seed)
            obs = d.create_group("obs")
            obs.create_dataset("agentview_image", data=ep.images, compression="gzip")
            obs.create_dataset("robot0_eef_pos", data=ep.states[:, :3])
            obs.create_dataset("robot0_eef_rot", data=ep.states[:, 3:6])
            obs.create_dataset("robot0_gripper", data=ep.states[:, 6:7])
            obs.create_dataset("object", data=np.asarray(ep.object_poses, dtype=np.float32))
            obs.create_dataset("target_mask", data=ep.masks.astype(np.uint8), compression="gzip")
            d.create_dataset("actions", data=ep.actions)
            if ep.sim_states is not None:
                d.create_dataset("states", data=ep.sim_states)
            last = np.zeros(len(ep), np.float32)
            last[-1] = 1.0
            d.create_dataset("rewards", data=last)
            d.create_dataset("dones", data=last.astype(np.uint8))
            total += len(ep)
        grp.attrs["total"] = total
        grp.attrs["env_args"] = json.dumps({"env_name": ds.meta["task"], "type": "sfbench",
                                            "env_kwargs": ds.meta.get("task_config", {})})
        n_valid = max(1, len(names) // 10) if len(names) > 1 else 0
        mask = f.create_group("mask")
        mask.create_dataset("train", data=np.array(names[:len(names) - n_valid], dtype="S"))
        mask.create_dataset("valid", data=np.array(names[len(names) - n_valid:], dtype="S"))
    tmp.replace(out)
    return out


def export(data: str | Path, out: str | Path, fmt: str) -> Path:
    if fmt not in FORMATS:
        raise SfbenchError(f"unknown --format '{fmt}'; valid: {', '.join(FORMATS)}")
    if fmt == "lerobot":
        from robustbench_sf.export_lerobot import export_lerobot
        return export_lerobot(data, out)
    return export_robomimic(data, out)
