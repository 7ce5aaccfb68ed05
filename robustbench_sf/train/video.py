"""Rollout videos (GIF or MP4 by file extension) via imageio."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import imageio.v2 as imageio
import numpy as np

from robustbench_sf.errors import SfbenchError
from robustbench_sf.protocol.conditions import get_condition
from robustbench_sf.rollout.seeding import EpisodeStreams
from robustbench_sf.train.demos import expert_episode, make_perturbations, make_task


def write_video(path: str | Path, frames: Sequence[np.ndarray], fps: int = 20) -> Path:
    """Write (H, W, 3) uint8 frames to ``path``: ``.mp4`` (H.264 through imageio-ffmpeg's bundled
    ffmpeg; even sizes kept as they are) or ``.gif``; any other suffix is a one-line error."""
    path = Path(path)
    if path.suffix not in (".mp4", ".gif"):
        raise SfbenchError(f"video {path}: use a .mp4 or .gif file name")
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".gif":
        imageio.mimsave(path, list(frames), duration=1000 / fps, loop=0)
    else:
        imageio.mimsave(path, list(frames), fps=fps, macro_block_size=2)
    return path


def episode_video_path(task: str, condition: str, policy: str, seed: int, episode: int, success: bool,
                       fmt: str = "mp4") -> Path:
    """Where ``sfbench run --record`` puts an episode's video, relative to the results store's
    parent directory: ``videos/<task>/<condition>/<policy>_seed<s>_ep<i>_<success|failure>.<fmt>``."""
    outcome = "success" if success else "failure"
    return Path("videos") / task / condition / f"{policy.replace(':', '_')}_seed{seed}_ep{episode}_{outcome}.{fmt}"


def video_bytes(suffix: str, frames: Sequence[np.ndarray], fps: int = 20) -> bytes:
    """``frames`` encoded as a ``suffix`` (.mp4 / .gif) file's bytes (a remote worker sends these
    to the driver)."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        return write_video(Path(tmp) / f"v{suffix}", frames, fps).read_bytes()


def expert_video(task_name: str, path: str | Path, condition: str | None = None, extra: Sequence[str] = (),
                 seed: int = 42, index: int = 0, conditions_file: str | None = None) -> tuple[Path, bool]:
    """Record the expert's episode ``index`` and write it to ``path``; returns (path, success)."""
    from robustbench_sf.protocol.definition import default_condition

    condition = condition or default_condition()
    env = make_task(task_name).make_env()
    perturbations = get_condition(condition, conditions_file).build() + make_perturbations(extra)
    label = "+".join([condition, *extra])
    out = expert_episode(env, EpisodeStreams(seed, task_name, label, index), perturbations, record=True, tail=10)
    env.close()
    return write_video(path, out.episode.images), out.success
