"""Rollout videos (GIF or MP4 by file extension) via imageio."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import imageio.v2 as imageio
import numpy as np

from robustbench_sf.conditions import get_condition
from robustbench_sf.demos import expert_episode, make_perturbations, make_task
from robustbench_sf.seeding import EpisodeStreams


def write_video(path: str | Path, frames: Sequence[np.ndarray], fps: int = 20) -> Path:
    """Write (H, W, 3) uint8 frames; ``.gif`` needs nothing extra, ``.mp4`` needs imageio-ffmpeg."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".gif":
        imageio.mimsave(path, list(frames), duration=1000 / fps, loop=0)
    else:
        imageio.mimsave(path, list(frames), fps=fps)
    return path


def expert_video(task_name: str, path: str | Path, condition: str = "level0", extra: Sequence[str] = (),
                 seed: int = 42, index: int = 0, conditions_file: str | None = None) -> Path:
    """Record the expert's episode ``index`` and write it with its outcome in the file name."""
    env = make_task(task_name).make_env()
    perturbations = get_condition(condition, conditions_file).build() + make_perturbations(extra)
    label = "+".join([condition, *extra])
    out = expert_episode(env, EpisodeStreams(seed, task_name, label, index), perturbations, record=True, tail=10)
    env.close()
    path = Path(path)
    path = path.with_name(f"{path.stem}_{'success' if out.success else 'failure'}{path.suffix}")
    return write_video(path, out.episode.images)
