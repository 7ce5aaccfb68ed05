"""Demo datasets out to the formats other tools read.

robomimic hdf5 (``export_robomimic``), the layout robomimic's ``SequenceDataset`` reads with its
default arguments (``load_next_obs=True``; tested with robomimic 0.3.0's own loader)::

    data/                          attrs: total (steps), env_args (JSON: env_name = the sfbench task,
                                   type = 1 (robomimic's EnvType.ROBOSUITE_TYPE: robosuite models),
                                   env_kwargs = the task config; roll out with sfbench, not EnvRobosuite)
      demo_<i>/                    attrs: num_samples, seed, model_file (the scene's MJCF)
        obs/agentview_image        (T, H, W, 3) uint8, the policy camera
        obs/robot0_eef_pos         (T, 3) float32, metres (world frame)
        obs/robot0_eef_quat        (T, 4) float32, world-frame orientation, (x, y, z, w) as robosuite's
        obs/robot0_eef_rotvec      (T, 3) float32, sfbench's state rotation: radians, relative to the
                                   nominal gripper-down frame (``api.EEF_NOMINAL_FRAME``)
        obs/robot0_gripper_width   (T, 1) float32, finger opening in metres (0 = closed)
        obs/object                 (T, n_objects * 7) float32, positions (m) + quaternions (w, x, y, z)
        obs/target_mask            (T, H, W) uint8, 1 on the target object
        next_obs/...               the same keys one step later (the last step repeats its own)
        actions                    (T, 7) float32, absolute eef targets: position, axis-angle, gripper
        rewards, dones             (T,) float32 / uint8: 1 on the last step (every demo succeeds)
        states                     (T, S) float64, the MuJoCo physics state (mj_getState, mjSTATE_FULLPHYSICS)
                                   each observation was rendered from; only for demos that recorded it
    mask/train, mask/valid         demo names, a 90 / 10 split in episode order
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from robustbench_sf.errors import SfbenchError
from robustbench_sf.train.data import DemoDataset

FORMATS = ("robomimic", "lerobot")


ROBOSUITE_ENV_TYPE = 1
"""robomimic's ``EnvType.ROBOSUITE_TYPE``."""


def _observations(ep) -> dict[str, tuple[np.ndarray, bool]]:
    """key -> (array, compress) of one episode's robomimic observations."""
    from scipy.spatial.transform import Rotation

    from robustbench_sf.api import EEF_NOMINAL_FRAME

    world = Rotation.from_matrix(EEF_NOMINAL_FRAME @ Rotation.from_rotvec(ep.states[:, 3:6]).as_matrix())
    return {"agentview_image": (ep.images, True),
            "robot0_eef_pos": (ep.states[:, :3], False),
            "robot0_eef_quat": (world.as_quat().astype(np.float32), False),
            "robot0_eef_rotvec": (ep.states[:, 3:6], False),
            "robot0_gripper_width": (ep.states[:, 6:7], False),
            "object": (np.asarray(ep.object_poses, dtype=np.float32), False),
            "target_mask": (ep.masks.astype(np.uint8), True)}


def export_robomimic(data: str | Path, out: str | Path) -> Path:
    import os
    import tempfile

    import h5py

    from robustbench_sf.train.demos import make_task

    ds = DemoDataset(data)
    out = Path(out)
    if out.exists():
        raise SfbenchError(f"{out} exists; export to a new file")
    out.parent.mkdir(parents=True, exist_ok=True)
    env = make_task(ds.meta["task"]).make_env(32)
    try:
        model_xml = env.model_xml()
    finally:
        env.close()
    fd, tmp_name = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent)  # ours alone
    os.close(fd)
    tmp = Path(tmp_name)
    names = []
    try:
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
                d.attrs["model_file"] = model_xml
                nxt = np.minimum(np.arange(len(ep)) + 1, len(ep) - 1)
                for key, (arr, compress) in _observations(ep).items():
                    kw = {"compression": "gzip"} if compress else {}
                    d.create_dataset(f"obs/{key}", data=arr, **kw)
                    d.create_dataset(f"next_obs/{key}", data=arr[nxt], **kw)
                d.create_dataset("actions", data=ep.actions)
                if ep.sim_states is not None:
                    d.create_dataset("states", data=ep.sim_states)
                last = np.zeros(len(ep), np.float32)
                last[-1] = 1.0
                d.create_dataset("rewards", data=last)
                d.create_dataset("dones", data=last.astype(np.uint8))
                total += len(ep)
            grp.attrs["total"] = total
            grp.attrs["env_args"] = json.dumps({"env_name": ds.meta["task"], "type": ROBOSUITE_ENV_TYPE,
                                                "env_kwargs": ds.meta.get("task_config", {})})
            n_valid = max(1, len(names) // 10) if len(names) > 1 else 0
            mask = f.create_group("mask")
            mask.create_dataset("train", data=np.array(names[:len(names) - n_valid], dtype="S"))
            mask.create_dataset("valid", data=np.array(names[len(names) - n_valid:], dtype="S"))
        tmp.replace(out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return out


def export(data: str | Path, out: str | Path, fmt: str) -> Path:
    if fmt not in FORMATS:
        raise SfbenchError(f"unknown --format '{fmt}'; valid: {', '.join(FORMATS)}")
    if fmt == "lerobot":
        from robustbench_sf.train.export_lerobot import export_lerobot
        return export_lerobot(data, out)
    return export_robomimic(data, out)
