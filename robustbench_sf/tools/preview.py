"""Preview grids: what a condition does to a task's scenes, as one PNG."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from robustbench_sf.errors import SfbenchError
from robustbench_sf.protocol.conditions import get_condition
from robustbench_sf.rollout.episode import PerturbedEpisode
from robustbench_sf.rollout.seeding import EpisodeStreams
from robustbench_sf.train.demos import make_task

CELL = 192  #: pixels per preview tile


def condition_frames(env, streams, perturbations, max_steps: int = 400) -> list[tuple[str, np.ndarray]]:
    """[("start", first frame)] or, if a perturbation acts mid-rollout, the frames just before and
    just after it acts (the scripted expert drives the arm until then)."""
    episode = PerturbedEpisode(env, streams, perturbations)
    obs = episode.start()
    frames = [("start", obs["image"])]
    if any(p.acts_mid_rollout for p in perturbations):
        expert = env.task.make_expert()
        expert.reset(env)
        for t in range(max_steps):
            before = env.observe(privileged=False)["image"]
            if episode.before_step(t):
                frames = [("before", before), ("after", env.observe(privileged=False)["image"])]
                break
            env.apply(expert.act(env))
    episode.end()
    return frames


def preview_grid(task_name: str, condition: str, n: int, out: str | Path, seed: int = 42,
                 conditions_file: str | None = None) -> Path:
    if n <= 0:
        raise SfbenchError(f"--n must be positive, got {n}")
    cond = get_condition(condition, conditions_file)
    perturbations = cond.build()
    env = make_task(task_name).make_env()
    tiles = []
    for i in range(n):
        frames = condition_frames(env, EpisodeStreams(seed, task_name, condition, i), perturbations)
        for label, image in frames:
            tile = Image.fromarray(image).resize((CELL, CELL), Image.NEAREST)
            ImageDraw.Draw(tile).text((4, 4), f"ep {i} {label}", fill=(255, 255, 0))
            tiles.append(tile)
    env.close()
    per_ep = len(tiles) // n
    cols = max(per_ep, min(n * per_ep, 8 if per_ep == 1 else 2 * per_ep * 2))
    rows = -(-len(tiles) // cols)
    grid = Image.new("RGB", (cols * CELL, rows * CELL + 20), (20, 20, 20))
    ImageDraw.Draw(grid).text((4, rows * CELL + 4), f"{task_name} / {condition}: {cond.summary()}",
                              fill=(255, 255, 255))
    for k, tile in enumerate(tiles):
        grid.paste(tile, ((k % cols) * CELL, (k // cols) * CELL))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    grid.save(out)
    return out
