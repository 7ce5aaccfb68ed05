"""How far does the target move in the policy's image per centimetre it moves on the table?

    python benchmarks/camera_resolution.py [--size 84] [--tasks pick_cube,close_box]

Puts the task's target object at five points of its workspace, moves it 4 cm along each table
axis, and prints the shift of the target mask's centroid in pixels per centimetre at the given
image size. A policy can only read a position from the image if this is well above ~1 px/cm.
"""
from __future__ import annotations

import argparse

import numpy as np

import robustbench_sf  # noqa: F401
from robustbench_sf.registry import TASKS

STEP = 0.04  #: m


def centroid(env) -> np.ndarray:
    ys, xs = np.nonzero(env.observe(privileged=True)["target_mask"])
    return np.array([xs.mean(), ys.mean()])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--size", type=int, default=84)
    ap.add_argument("--tasks", default="pick_cube,close_box")
    args = ap.parse_args()
    print("| task | point (x, y) m | px/cm along x | px/cm along y |\n|---|---|---|---|")
    for name in args.tasks.split(","):
        env = TASKS.get(name)(image_size=args.size).make_env()
        env.reset(np.random.default_rng(0))
        target = env.task.target_object
        x0, x1, y0, y1 = env.task.config.workspace
        points = [((x0 + x1) / 2, (y0 + y1) / 2), (x0, y0), (x0, y1 - STEP), (x1 - STEP, y0), (x1 - STEP, y1 - STEP)]
        worst = np.inf
        for px, py in points:
            pose = env.body_pose(target)
            shifts = []
            for dx, dy in ((STEP, 0.0), (0.0, STEP)):
                env.set_object_pose(target, np.array([px, py, pose[2]]))
                a = centroid(env)
                env.set_object_pose(target, np.array([px + dx, py + dy, pose[2]]))
                shifts.append(np.linalg.norm(centroid(env) - a) / (100 * STEP))
            worst = min(worst, *shifts)
            print(f"| {name} | ({px:+.2f}, {py:+.2f}) | {shifts[0]:.2f} | {shifts[1]:.2f} |", flush=True)
        print(f"| {name} | worst | {worst:.2f} | |")
        env.close()


if __name__ == "__main__":
    main()
