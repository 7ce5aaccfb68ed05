"""Demo datasets in the LeRobot v3.0 dataset layout (`sfbench export --format lerobot`), so
`lerobot-train` and ``LeRobotDataset(repo_id, root=DIR)`` read sfbench demos.

    meta/info.json                       codebase_version "v3.0", fps, features, path templates
    meta/tasks.parquet                   index: the task's instruction, column task_index
    meta/stats.json                      min / max / mean / std / count per feature (images in [0, 1])
    meta/episodes/chunk-000/file-000.parquet
                                         per episode: length, tasks, where its frames and video are
    data/chunk-000/file-000.parquet      one row per step: observation.state (7,), action (7,),
                                         timestamp, frame_index, episode_index, index, task_index
    videos/observation.images.front/chunk-000/file-NNN.mp4
                                         one H.264 video per episode (N = episode index), 20 fps

Object poses (privileged: no sfbench policy sees them) are left out, so a LeRobot policy trained on
the export sees what sfbench's policies see: the camera and the proprioceptive state. Units as in
sfbench: state = eef position (m), rotation vector (rad), gripper opening (m); action = absolute
eef target position (m), rotation vector (rad), gripper (-1 open .. 1 closed). Images go through
H.264 (yuv420p), so they read back close to, not equal to, the PNG frames of the demos.
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from robustbench_sf.errors import SfbenchError
from robustbench_sf.train.data import DemoDataset

CODEBASE_VERSION = "v3.0"
IMAGE_KEY = "observation.images.front"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
CHUNK_SIZE = 1000  #: files per chunk directory, LeRobot's default


def _features(ds: DemoDataset, fps: int) -> dict:
    size = ds.meta["image_size"]
    scalar = {"shape": [1], "names": None}
    return {
        IMAGE_KEY: {"dtype": "video", "shape": [size, size, 3], "names": ["height", "width", "channels"],
                    "info": {"video.height": size, "video.width": size, "video.codec": "h264",
                             "video.pix_fmt": "yuv420p", "video.is_depth_map": False, "video.fps": fps,
                             "video.channels": 3, "has_audio": False}},
        "observation.state": {"dtype": "float32", "shape": [7],
                              "names": ["x", "y", "z", "rx", "ry", "rz", "gripper_opening"]},
        "action": {"dtype": "float32", "shape": [7], "names": ["x", "y", "z", "rx", "ry", "rz", "gripper"]},
        "timestamp": {"dtype": "float32", **scalar},
        "frame_index": {"dtype": "int64", **scalar},
        "episode_index": {"dtype": "int64", **scalar},
        "index": {"dtype": "int64", **scalar},
        "task_index": {"dtype": "int64", **scalar},
    }


def _stats(x: np.ndarray) -> dict:
    x = np.asarray(x, dtype=np.float64)
    return {"min": x.min(0).tolist(), "max": x.max(0).tolist(), "mean": x.mean(0).tolist(),
            "std": x.std(0).tolist(), "count": [len(x)]}


def _image_stats(images: np.ndarray) -> dict:
    """Per channel over every pixel, scaled to [0, 1], shaped (3, 1, 1) as LeRobot stores them."""
    flat = images.reshape(-1, 3).astype(np.float64) / 255.0
    s = _stats(flat)
    return {k: (v if k == "count" else [[[c]] for c in v]) for k, v in {**s, "count": [len(images)]}.items()}


def instruction(task: str) -> str:
    """The natural-language task LeRobot stores per episode (``api.task_instruction`` of the task)."""
    from robustbench_sf.api import task_instruction
    from robustbench_sf.registry import TASKS

    return task_instruction(TASKS.get(task))


def export_lerobot(data: str | Path, out: str | Path) -> Path:
    """Write demo dataset ``data`` as a LeRobot v3.0 dataset directory ``out`` (a new one)."""
    from robustbench_sf.train.video import write_video

    ds = DemoDataset(data)
    out = Path(out)
    if out.exists():
        raise SfbenchError(f"{out} exists; export to a new directory")
    fps = int(ds.meta.get("task_config", {}).get("control_freq", 20))
    import tempfile

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))  # ours alone
    try:
        _write(ds, tmp, fps, write_video)
        tmp.replace(out)
    except OSError as exc:
        raise SfbenchError(f"could not write the LeRobot dataset {out}: {exc.strerror or exc}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def _write(ds: DemoDataset, root: Path, fps: int, write_video) -> None:
    task = instruction(ds.meta["task"])
    rows, episodes = [], []
    start = 0
    for i in range(len(ds.episodes)):
        ep = ds.episode(i)
        n = len(ep)
        write_video(root / VIDEO_PATH.format(video_key=IMAGE_KEY, chunk_index=i // CHUNK_SIZE,
                                             file_index=i % CHUNK_SIZE), ep.images, fps=fps)
        for t in range(n):
            rows.append({"observation.state": ep.states[t].astype(np.float32),
                         "action": ep.actions[t].astype(np.float32), "timestamp": np.float32(t / fps),
                         "frame_index": t, "episode_index": i, "index": start + t, "task_index": 0})
        episodes.append({"episode_index": i, "tasks": [task], "length": n,
                         "data/chunk_index": 0, "data/file_index": 0,
                         "dataset_from_index": start, "dataset_to_index": start + n,
                         f"videos/{IMAGE_KEY}/chunk_index": i // CHUNK_SIZE,
                         f"videos/{IMAGE_KEY}/file_index": i % CHUNK_SIZE,
                         f"videos/{IMAGE_KEY}/from_timestamp": 0.0,
                         f"videos/{IMAGE_KEY}/to_timestamp": n / fps,
                         "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0})
        start += n
    features = _features(ds, fps)
    data_file = root / DATA_PATH.format(chunk_index=0, file_index=0)
    data_file.parent.mkdir(parents=True, exist_ok=True)
    columns = {k: [r[k] for r in rows] for k in rows[0]}
    arrays = {}
    for key, values in columns.items():
        ft = features[key]
        if ft["shape"] == [1]:
            arrays[key] = pa.array(values, pa.float32() if ft["dtype"] == "float32" else pa.int64())
        else:
            arrays[key] = pa.array([v.tolist() for v in values], pa.list_(pa.float32(), ft["shape"][0]))
    pq.write_table(pa.table(arrays), data_file)
    meta = root / "meta"
    (meta / "episodes" / "chunk-000").mkdir(parents=True, exist_ok=True)
    pd.DataFrame(episodes).to_parquet(meta / "episodes" / "chunk-000" / "file-000.parquet", index=False)
    pd.DataFrame({"task_index": [0]}, index=pd.Index([task], name="task")).to_parquet(meta / "tasks.parquet")
    stats = {"observation.state": _stats(ds.states), "action": _stats(ds.actions),
             IMAGE_KEY: _image_stats(ds.images)}
    stats.update({k: _stats(np.asarray(columns[k], np.float64)[:, None])
                  for k in ("timestamp", "frame_index", "episode_index", "index", "task_index")})
    (meta / "stats.json").write_text(json.dumps(stats, indent=1))
    info = {"codebase_version": CODEBASE_VERSION, "robot_type": "panda", "total_episodes": len(episodes),
            "total_frames": start, "total_tasks": 1, "chunks_size": CHUNK_SIZE, "data_files_size_in_mb": 100,
            "video_files_size_in_mb": 200, "fps": fps, "splits": {"train": f"0:{len(episodes)}"},
            "data_path": DATA_PATH, "video_path": VIDEO_PATH, "features": features,
            "sfbench": {"task": ds.meta["task"], "task_config": ds.meta.get("task_config", {}),
                        "image_size": ds.meta["image_size"]}}
    (meta / "info.json").write_text(json.dumps(info, indent=1))
