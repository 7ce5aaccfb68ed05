"""Env steps per second with the camera on, vs robosuite's defaults and vs physics alone.

    python benchmarks/env_throughput.py [--steps 150] [--task close_box]

Prints one table (median over 3 repeats of ``--steps`` steps each, after a warm-up) and the ratios
the foundation issue targets: ours@128 / robosuite-default@128 (>= 4x) and
physics-only / ours@128 (<= 2x).
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import robustbench_sf  # noqa: F401  (MUJOCO_GL=egl)


def rate(step, steps: int, repeats: int = 3, warmup: int = 100) -> float:
    for _ in range(warmup):
        step()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            step()
        out.append(steps / (time.perf_counter() - t0))
    return statistics.median(out)


def robosuite_default(size: int | None):
    """robosuite's Lift with its default renderer settings (shadows, MSAA, visual meshes)."""
    import robosuite as suite
    from robosuite.controllers import load_composite_controller_config

    cam = size is not None
    env = suite.make("Lift", robots="Panda", controller_configs=load_composite_controller_config(
        controller="BASIC", robot="Panda"), has_renderer=False, has_offscreen_renderer=cam, use_camera_obs=cam,
        camera_names="agentview", camera_heights=size or 84, camera_widths=size or 84, hard_reset=False)
    env.reset()
    zero = np.zeros(env.action_dim)
    return lambda: env.step(zero)


def ours(task_name: str, size: int | None, mask: bool = False):
    from robustbench_sf.registry import TASKS
    from robustbench_sf.tasks.env import SfEnv

    task = TASKS.get(task_name)()
    env = SfEnv(task, image_size=size or 84)
    env.reset(np.random.default_rng(0))
    hold = np.concatenate([env.eef_pos(), np.zeros(3), [-1.0]]).astype(np.float32)
    if size is None:  # physics + controller only: the same step without rendering
        return lambda: env.apply(hold)
    return lambda: env.step(hold, privileged=mask)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--task", default="close_box")
    args = ap.parse_args()
    rows = {}
    rows["robosuite Lift, physics only"] = rate(robosuite_default(None), args.steps)
    for size in (84, 128):
        rows[f"robosuite Lift, default camera {size}px"] = rate(robosuite_default(size), args.steps)
    rows[f"sfbench {args.task}, physics only"] = rate(ours(args.task, None), args.steps)
    for size in (84, 128, 448):
        rows[f"sfbench {args.task}, camera {size}px"] = rate(ours(args.task, size), args.steps)
    rows[f"sfbench {args.task}, camera 128px + target mask"] = rate(ours(args.task, 128, mask=True), args.steps)
    width = max(map(len, rows))
    print(f"{'configuration':<{width}}  steps/s")
    for name, value in rows.items():
        print(f"{name:<{width}}  {value:8.1f}")
    ours128 = rows[f"sfbench {args.task}, camera 128px"]
    print(f"\nours@128 / robosuite default@128 = {ours128 / rows['robosuite Lift, default camera 128px']:.2f}x "
          "(target >= 4)")
    print(f"physics-only / ours@128 = {rows[f'sfbench {args.task}, physics only'] / ours128:.2f}x (target <= 2)")


if __name__ == "__main__":
    main()
