"""Harness overhead: steps/s of the runner (episode loop + perturbation hooks + results store) with
the scripted expert, vs a bare loop over the same env stepping the same expert.

    python benchmarks/harness_overhead.py [--task pick_cube] [--episodes 10]
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import robustbench_sf  # noqa: F401
from robustbench_sf.rollout.seeding import EpisodeStreams
from robustbench_sf.run.block import run_job
from robustbench_sf.run.runner import Job, RunSpec
from robustbench_sf.train.demos import make_task


def bare(env, task: str, i: int) -> int:
    env.reset(EpisodeStreams(42, task, "level0", i).scene())
    expert = env.task.make_expert()
    expert.reset(env)
    for t in range(env.config.horizon):
        env.step(expert.act(env), privileged=False)
        if env.is_success():
            return t + 1
    return env.config.horizon


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--task", default="pick_cube")
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    env = make_task(args.task, image_size=84).make_env()
    with tempfile.TemporaryDirectory() as tmp:
        spec = RunSpec(args.task, ("level0",), ("expert",), (42,), args.episodes, "quick", results=tmp)
        run_job(spec, Job("expert", None, "none", "level0", "bench", 42, 0))  # warm-up: builds the runner's env
        bare_rates, runner_rates = [], []
        for r in range(args.repeats):
            t0 = time.perf_counter()
            steps = sum(bare(env, args.task, i) for i in range(args.episodes))
            bare_rates.append(steps / (time.perf_counter() - t0))
            t0 = time.perf_counter()
            for i in range(args.episodes):
                run_job(spec, Job("expert", None, f"r{r}", "level0", "bench", 42, i))
            runner_rates.append(steps / (time.perf_counter() - t0))
    b, h = statistics.median(bare_rates), statistics.median(runner_rates)
    print(f"{args.task}, 84 px, expert, {args.episodes} episodes x {args.repeats} repeats (median)")
    print(f"  bare loop : {b:7.1f} steps/s")
    print(f"  runner    : {h:7.1f} steps/s")
    print(f"  overhead  : {100 * (b / h - 1):5.1f} % (target < 10 %)")


if __name__ == "__main__":
    main()
