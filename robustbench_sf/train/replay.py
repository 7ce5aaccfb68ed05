"""Replay recorded demos: re-render their simulator states under another condition or at another
resolution, without rerunning the expert (``sfbench replay``).

Each demo step stores the MuJoCo physics state its observation was rendered from (``sim_state``).
Replaying sets that state, recomputes kinematics and renders again, so at the demo's own condition
and size the frames are bit-identical to the recorded ones. Only visual perturbations (those that
change neither physics nor the scene mid-rollout: background, lighting, a plugin's camera shift) can
be applied: a translation or a displacement would contradict the recorded states.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from robustbench_sf.errors import SfbenchError


def replayable(perturbations) -> None:
    """One-line refusal of perturbations that change physics or act mid-rollout."""
    bad = [p.name for p in perturbations
           if getattr(p, "changes_physics", False) or getattr(p, "acts_mid_rollout", False)]
    if bad:
        raise SfbenchError(f"replay re-renders recorded states, so it can apply visual perturbations only; "
                           f"{', '.join(bad)} change{'s' if len(bad) == 1 else ''} the physics")


def replay_episode(env, sim_states: np.ndarray, perturbations=(), streams=None) -> tuple[np.ndarray, np.ndarray]:
    """Render ``sim_states`` (T, S) in ``env`` after the perturbations' ``on_model`` hooks (drawn
    from ``streams``, an ``EpisodeStreams``). Returns images (T, H, W, 3) uint8 and target masks
    (T, H, W) bool; the perturbations are undone afterwards."""
    replayable(perturbations)
    for p in perturbations:
        p.on_model(env, streams.perturbation(p.name))
    try:
        images, masks = [], []
        for state in sim_states:
            env.set_sim_state(state)
            obs = env.observe(privileged=True)
            images.append(obs["image"])
            masks.append(obs["target_mask"])
    finally:
        for p in reversed(list(perturbations)):
            p.undo(env)
    return np.stack(images), np.stack(masks)


def replay_dataset(data: str | Path, out: str | Path | None = None, condition: str | None = None,
                   image_size: int | None = None, episodes: list[int] | None = None, video: str | Path | None = None,
                   conditions_file: str | None = None, progress: bool = True) -> dict:
    """Re-render demo dataset ``data`` under ``condition`` at ``image_size`` (default: the dataset's).
    ``out``: write a new dataset (same states and actions, new images and masks); ``video``: also
    write the first replayed episode as a video. Returns {"episodes", "steps", "out", "video"}."""
    from robustbench_sf.protocol.conditions import get_condition
    from robustbench_sf.protocol.definition import default_condition
    from robustbench_sf.rollout.seeding import EpisodeStreams
    from robustbench_sf.train.data import DemoDataset, write_dataset
    from robustbench_sf.train.demos import make_task
    from robustbench_sf.util.progress import CountBar

    condition = condition or default_condition()
    from robustbench_sf.util import inputs

    if out is None and video is None:
        raise SfbenchError("replay needs --out (a new dataset) and/or --video")
    inputs.image_size(image_size)
    if out is not None and Path(out).resolve() == Path(data).resolve():
        raise SfbenchError(f"--out {out} is the dataset being replayed; write the replay to a new directory")
    ds = DemoDataset(data)
    if ds.sim_states is None:
        raise SfbenchError(f"{data} has no simulator states (made before sfbench recorded them); "
                           f"regenerate it with `sfbench demos`")
    perturbations = get_condition(condition, conditions_file).build()
    replayable(perturbations)
    meta = ds.meta
    size = image_size or meta["image_size"]
    task = make_task(meta["task"], **{**_scene_config(meta), "image_size": size})
    env = task.make_env()
    chosen = list(range(len(ds.episodes))) if episodes is None else episodes
    bad = [i for i in chosen if not 0 <= i < len(ds.episodes)]
    if bad:
        raise SfbenchError(f"--episode {bad[0]} is not in {data} (it has {len(ds.episodes)} episodes)")
    replayed, bar = [], CountBar("replay", len(chosen), progress)
    try:
        for i in chosen:
            ep = ds.episode(i)
            streams = EpisodeStreams(int(meta.get("seed", 0)), meta["task"], condition, i, "replay")
            ep.images, ep.masks = replay_episode(env, ep.sim_states, perturbations, streams)
            replayed.append(ep)
            bar.advance(f"episode {i}")
    finally:
        bar.close()
        env.close()
    written = None
    if out is not None:
        kept = {k: v for k, v in meta.items() if k not in ("episodes", "n_steps")}
        written = str(write_dataset(out, replayed, {**kept, "image_size": size, "replayed_from": str(data),
                                                    "replay_condition": condition}))
    if video is not None:
        from robustbench_sf.train.video import write_video
        video = str(write_video(video, replayed[0].images))
    return {"episodes": len(replayed), "steps": sum(len(e) for e in replayed), "out": written, "video": video}


def _scene_config(meta: dict) -> dict:
    """The task config the demos were made with (tuples restored from JSON lists)."""
    return {k: tuple(v) if isinstance(v, list) else v for k, v in meta.get("task_config", {}).items()}
