"""Can a task be solved without looking? Replays fixed motions open-loop on every level0 scene.

    python benchmarks/blind_motion.py [--episodes 30] [--tasks close_box,pick_cube,push_cube]

The fixed motion is the scripted expert's action sequence on the task's nominal scene (no jitter,
the first hinge side, the centre lane): the best a policy that never reads the image could do if it
memorised the average demonstration. The raster repeats that motion shifted across the table
(``--raster`` y offsets, m) with a transit above the scene between passes, cut at the horizon: a
blind controller that knows nothing of where the task's objects may be and tries everywhere in
turn. A task where either succeeds often does not measure vision. Prints success per task and
motion (Wilson 95 %).
"""
from __future__ import annotations

import argparse
import dataclasses

import numpy as np

import robustbench_sf  # noqa: F401
from robustbench_sf.analysis.stats import wilson
from robustbench_sf.rollout.episode import PerturbedEpisode
from robustbench_sf.rollout.seeding import EpisodeStreams
from robustbench_sf.tasks.base import step_toward
from robustbench_sf.train.demos import expert_episode, make_task


def nominal_motion(task: str) -> np.ndarray:
    """(T, 7) actions of the expert on the nominal scene (every per-episode draw pinned to its centre)."""
    base = make_task(task)
    pinned = {f.name: 0.0 for f in dataclasses.fields(base.config) if f.name in ("train_jitter", "yaw_jitter",
                                                                               "open_jitter")}
    if any(f.name == "hinge_sides" for f in dataclasses.fields(base.config)):
        pinned["hinge_sides"] = (0.0,)
    if any(f.name == "lanes" for f in dataclasses.fields(base.config)):
        pinned["lanes"] = (0.0,)
    env = make_task(task, **pinned).make_env()
    out = expert_episode(env, EpisodeStreams(0, task, "level0", 0), record=True, tail=0)
    env.close()
    return out.episode.actions


def raster_motion(actions: np.ndarray, offsets: list[float], transit_z: float, step: float = 0.02) -> np.ndarray:
    """(T, 7) actions: ``actions`` (absolute end-effector targets, m) replayed once per y offset (m),
    joined by transits that rise to ``transit_z`` (m), cross above the scene and come down to the
    next pass's first target, at most ``step`` m per control step (the expert's speed)."""
    passes = []
    for dy in offsets:
        shifted = actions.copy()
        shifted[:, 1] += dy
        passes.append(shifted)
    out = [passes[0]]
    for nxt in passes[1:]:
        here, hold = out[-1][-1, :3].copy(), out[-1][-1, 3:].copy()
        legs = []
        for goal in (np.array([here[0], here[1], transit_z]), np.array([*nxt[0, :2], transit_z]), nxt[0, :3]):
            while np.linalg.norm(goal - here) > 1e-9:
                here = step_toward(here, goal, step)
                legs.append(np.concatenate([here, hold]))
        out += [np.asarray(legs, dtype=actions.dtype), nxt]
    return np.concatenate(out)


def replay(task: str, actions: np.ndarray, episodes: int, seed: int = 42) -> int:
    env = make_task(task).make_env()
    wins = 0
    for i in range(episodes):
        episode = PerturbedEpisode(env, EpisodeStreams(seed, task, "level0", i), ())
        episode.start()
        for t in range(env.config.horizon):
            env.apply(actions[min(t, len(actions) - 1)])
            if env.is_success():
                wins += 1
                break
        episode.end()
    env.close()
    return wins


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--episodes", type=int, default=30)
    ap.add_argument("--tasks", default="close_box,pick_cube,push_cube")
    ap.add_argument("--raster", default="-0.15,0,0.15", help="y offsets (m) of the raster's passes")
    ap.add_argument("--transit-z", type=float, default=0.30, help="height (m) of the raster's transits")
    args = ap.parse_args()
    offsets = [float(v) for v in args.raster.split(",")]

    def cell(wins: int) -> str:
        lo, hi = wilson(wins, args.episodes)
        return f"{100 * wins / args.episodes:.0f} % [{100 * lo:.0f}-{100 * hi:.0f}] ({wins}/{args.episodes})"

    print(f"| task | fixed motion (level0 scenes) | raster y {args.raster} m |\n|---|---|---|")
    for task in args.tasks.split(","):
        motion = nominal_motion(task)
        raster = raster_motion(motion, offsets, args.transit_z)
        print(f"| {task} | {cell(replay(task, motion, args.episodes))} | "
              f"{cell(replay(task, raster, args.episodes))} |", flush=True)


if __name__ == "__main__":
    main()
