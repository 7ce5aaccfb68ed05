"""Scripted-expert success under every condition, per task: proves each perturbed scene is solvable.

    python benchmarks/expert_conditions.py [--episodes 50] [--tasks close_box,pick_cube,push_cube]

Prints a Markdown table (success %, with the count) and the per-episode cost of each condition's
set-up hooks (on_model + reset + on_reset, ms, median).
"""
from __future__ import annotations

import argparse
import statistics
import time

import robustbench_sf  # noqa: F401
from robustbench_sf.protocol.conditions import builtin_conditions
from robustbench_sf.rollout.episode import PerturbedEpisode
from robustbench_sf.rollout.seeding import EpisodeStreams
from robustbench_sf.train.demos import expert_episode, make_task


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--tasks", default="close_box,pick_cube,push_cube")
    ap.add_argument("--seed", type=int, default=42)
    args = ap.parse_args()
    conditions = builtin_conditions()
    tasks = args.tasks.split(",")
    rates, costs = {}, {}
    for task in tasks:
        env = make_task(task).make_env()
        for name, cond in conditions.items():
            perts = cond.build()
            ok, setup_ms = 0, []
            for i in range(args.episodes):
                t0 = time.perf_counter()
                episode = PerturbedEpisode(env, EpisodeStreams(args.seed, task, name, 10**6 + i), perts)
                episode.start()
                episode.end()
                setup_ms.append(1000 * (time.perf_counter() - t0))
                ok += expert_episode(env, EpisodeStreams(args.seed, task, name, i), perts).success
            rates[task, name] = ok
            costs[task, name] = statistics.median(setup_ms)
            print(f"{task:10s} {name:14s} {ok}/{args.episodes}  setup {costs[task, name]:.1f} ms", flush=True)
        env.close()
    print("\n| condition | " + " | ".join(tasks) + " |\n|---|" + "---|" * len(tasks))
    for name in conditions:
        print(f"| {name} | " + " | ".join(f"{100 * rates[t, name] / args.episodes:.0f}% ({rates[t, name]}/"
                                          f"{args.episodes})" for t in tasks) + " |")
    print("\nper-episode set-up cost (ms, median; level0 = reset alone)\n| condition | "
          + " | ".join(tasks) + " |\n|---|" + "---|" * len(tasks))
    for name in conditions:
        print(f"| {name} | " + " | ".join(f"{costs[t, name]:.1f}" for t in tasks) + " |")


if __name__ == "__main__":
    main()
