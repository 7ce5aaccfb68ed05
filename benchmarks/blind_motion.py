"""Can a task be solved without looking? Replays one fixed motion open-loop on every level0 scene.

    python benchmarks/blind_motion.py [--episodes 30] [--tasks close_box,pick_cube,push_cube]

The fixed motion is the scripted expert's action sequence on the task's nominal scene (no jitter,
the first hinge side, the centre lane): the best a policy that never reads the image could do if it
memorised the average demonstration. A task where this succeeds often does not measure vision. Prints success per task.
"""
from __future__ import annotations

import argparse
import dataclasses

import numpy as np

import robustbench_sf  # noqa: F401
from robustbench_sf.rollout.episode import PerturbedEpisode
from robustbench_sf.rollout.seeding import EpisodeStreams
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
    args = ap.parse_args()
    print("| task | fixed motion success (level0 scenes) |\n|---|---|")
    for task in args.tasks.split(","):
        wins = replay(task, nominal_motion(task), args.episodes)
        print(f"| {task} | {100 * wins / args.episodes:.0f}% ({wins}/{args.episodes}) |", flush=True)


if __name__ == "__main__":
    main()
