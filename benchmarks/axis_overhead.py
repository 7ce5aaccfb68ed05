"""What each perturbation costs the episode loop: an open-loop episode's wall time under a condition
against level 0 (the target: no axis slows the loop by more than 10 %).

    python benchmarks/axis_overhead.py [--task push_cube] [--steps 100] [--repeats 5]
                                       [-c camera_10cm -c dynamics_100 ...]

Each repeat times ``--steps`` control steps (render included) of one episode per condition, the
conditions interleaved, each round in an order rotated by one, so drift and a condition's place in
the round hit them alike; prints the median seconds per
episode and the ratio to level 0 measured in the same run. Run it on an idle machine.
"""
from __future__ import annotations

import argparse
import statistics
import time

import robustbench_sf  # noqa: F401  (MUJOCO_GL=egl)

AXES = ("camera_10cm", "dynamics_100", "noise_24", "blur_2px_jpeg_20", "appearance_100", "distractors_4", "delay_2",
        "table_8cm", "level2", "pos")


def episode_seconds(env, condition: str, index: int, steps: int) -> float:
    """Wall seconds of ``steps`` steps of the expert under ``condition`` (reset included)."""
    from robustbench_sf.policies.base import RandomPolicy
    from robustbench_sf.protocol.conditions import get_condition
    from robustbench_sf.rollout.episode import Rollout
    from robustbench_sf.rollout.seeding import EpisodeStreams

    perturbations = get_condition(condition).build()
    t0 = time.perf_counter()
    ep = Rollout(env, RandomPolicy(), EpisodeStreams(42, env.task.name, condition, index), perturbations,
                 stop_on_success=False)
    ep.start()
    while not ep.done and ep.t < steps:
        window = ep.advance()
        if window is None:
            break
        ep.give(ep.policy.act(window, ep.rng))
    if not ep.done:
        ep._finish()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="push_cube")
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("-c", "--condition", action="append", default=None)
    args = ap.parse_args()
    from robustbench_sf.train.demos import make_task

    conditions = ["level0", *(args.condition or AXES)]
    env = make_task(args.task, image_size=84).make_env()
    times = {c: [] for c in conditions}
    for r in range(args.repeats + 1):  # the first round warms up and is dropped
        shift = r % len(conditions)  # each round starts one condition later: no condition always runs first
        for c in conditions[shift:] + conditions[:shift]:
            s = episode_seconds(env, c, r, args.steps)
            if r:
                times[c].append(s)
    env.close()
    base = statistics.median(times["level0"])
    print(f"{args.task}, {args.steps} steps at 84 px, median of {args.repeats} (random policy, open loop)")
    print(f"{'condition':<14} {'s/episode':>10} {'x level0':>9}")
    for c in conditions:
        m = statistics.median(times[c])
        print(f"{c:<14} {m:>10.3f} {m / base:>9.3f}")


if __name__ == "__main__":
    main()
