"""Evaluation throughput per policy: batch 1 vs lockstep batches, side by side in one run.

    python benchmarks/eval_throughput.py [--task close_box] [--batch 8] [--steps 64] [--policies a2a,fm_dit]

For each policy (untrained, at the profile's widths and image size: compute does not depend on the
weights) it rolls out ``--batch`` episodes of ``--steps`` control steps (success never stops them)
once one at a time (``run_episode``) and once in lockstep (``run_episodes``, one batched policy call
per round), on one core (torch 1 thread). It also times the env alone (the same steps with a held
action). Prints episodes/s and env steps/s per core, the policy's share of episode time (time inside
act / act_batch over total), the batched/unbatched speed-up, and the issue's target: batched steps/s
>= 0.5x the env-only rate (policy share <= 50 %).
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import torch

import robustbench_sf  # noqa: F401  (MUJOCO_GL=egl)
from robustbench_sf.protocol.profiles import get_profile
from robustbench_sf.registry import POLICIES
from robustbench_sf.rollout.episode import run_episode, run_episodes
from robustbench_sf.rollout.seeding import EpisodeStreams
from robustbench_sf.train.demos import make_task

DEFAULT_POLICIES = "a2a,vita,fm_dit,ddpm_dit,score_unet,slotflow"


def env_only(env, task: str, steps: int, episodes: int) -> float:
    """Env steps/s (camera on, resets included as in an episode) holding the first observed pose:
    simulation + rendering alone."""
    t0, total = time.perf_counter(), 0
    for i in range(episodes):
        env.reset(EpisodeStreams(42, task, "level0", i).scene())
        obs = env.observe(privileged=False)
        hold = np.concatenate([obs["state"][:6], [1.0]]).astype(np.float32)
        for _ in range(steps):
            env.step(hold, privileged=False)
        total += steps
    return total / (time.perf_counter() - t0)


def timed(policy, envs, task: str, batch: int, lockstep: bool) -> tuple[float, float]:
    """(seconds, seconds inside the policy) for ``batch`` episodes."""
    streams = [EpisodeStreams(42, task, "level0", i) for i in range(batch)]
    t0 = time.perf_counter()
    if lockstep:
        recs = run_episodes(envs[:batch], policy, streams, stop_on_success=False)
    else:
        recs = [run_episode(envs[0], policy, s, stop_on_success=False) for s in streams]
    wall = time.perf_counter() - t0
    if lockstep:  # every asking episode records the call's time: count each call once per round
        chunks = [r["steps"] / policy.n_action_steps for r in recs]
        infer = recs[0]["infer_ms_mean"] / 1000 * max(chunks)
    else:
        infer = sum(r["infer_ms_mean"] / 1000 * r["steps"] / policy.n_action_steps for r in recs)
    return wall, infer


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="close_box")
    ap.add_argument("--profile", default="quick")
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--steps", type=int, default=64, help="control steps per episode")
    ap.add_argument("--policies", default=DEFAULT_POLICIES)
    args = ap.parse_args()
    torch.set_num_threads(1)
    prof = get_profile(args.profile)
    envs = [make_task(args.task, image_size=prof.image_size, horizon=args.steps).make_env()
            for _ in range(args.batch)]
    for env in envs:  # first reset and render of each env (GL context, buffers) outside the clock
        env_only(env, args.task, 2, 1)
    base = env_only(envs[0], args.task, args.steps, args.batch)
    print(f"{args.task}, profile {args.profile} ({prof.image_size} px), {args.steps} steps per episode, "
          f"1 torch thread; env alone: {base:.1f} steps/s")
    print(f"{'policy':12s} {'batch':>5s} {'eps/s':>7s} {'steps/s':>8s} {'policy %':>9s} {'x batch 1':>9s} "
          f"{'x env':>6s}")
    for name in args.policies.split(","):
        cls = POLICIES.get(name)
        torch.manual_seed(0)
        policy = cls(**prof.policy_overrides(cls))
        timed(policy, envs, args.task, 1, False)  # warm-up (first forward pass, allocator)
        rows = {}
        for b, lock in ((1, False), (args.batch, True)):
            wall, infer = timed(policy, envs, args.task, args.batch, lock)
            rows[b] = (args.batch / wall, args.batch * args.steps / wall, infer / wall)
        for b, (eps, sps, share) in rows.items():
            print(f"{name:12s} {b:5d} {eps:7.3f} {sps:8.1f} {100 * share:8.0f}% {sps / rows[1][1]:9.2f} "
                  f"{sps / base:6.2f}")
    for env in envs:
        env.close()


if __name__ == "__main__":
    main()
