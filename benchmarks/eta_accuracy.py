"""How close `sfbench reproduce`'s evaluation estimate comes to the evaluation it predicts.

    python benchmarks/eta_accuracy.py [--task close_box] [--condition level2] [--episodes 10]
                                      [--batch 10] [--policies fm_dit,ddpm_dit]

For each policy: untrained weights at the quick profile (compute does not depend on the weights,
and an untrained policy fails every episode, so each runs to the horizon: the case the estimate
bounds) are saved to a temporary checkpoint; ``estimate`` predicts ``--episodes`` episodes on one
worker, then the real ``run`` (one supervised worker, batched as asked) is timed on the same
machine right after. Prints estimate, measured wall time (worker start-up included) and their
ratio; the estimate is meant to be an upper bound of the evaluation loop, so a ratio >= ~0.8 with
start-up counted is the target.
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import torch

import robustbench_sf  # noqa: F401  (MUJOCO_GL=egl)
from robustbench_sf.protocol.profiles import get_profile
from robustbench_sf.registry import POLICIES
from robustbench_sf.run.runner import RunSpec, run
from robustbench_sf.tools.estimate import estimate
from robustbench_sf.train.checkpoint import save_policy


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="close_box")
    ap.add_argument("--condition", default="level2")
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--batch", type=int, default=10)
    ap.add_argument("--policies", default="fm_dit,ddpm_dit")
    args = ap.parse_args()
    prof = get_profile("quick")
    print(f"{args.task} / {args.condition}, {args.episodes} untrained-policy episodes (each to the horizon), "
          f"batch {args.batch}, 1 worker")
    print(f"{'policy':12s} {'estimate s':>10s} {'measured s':>10s} {'est/meas':>8s}")
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.policies.split(","):
            cls = POLICIES.get(name)
            torch.manual_seed(0)
            policy = cls(**prof.policy_overrides(cls))
            ckpt = save_policy(policy, Path(tmp) / f"{name}.safetensors",
                               train_meta={"task": args.task, "image_size": prof.image_size})
            est = estimate(args.task, "quick", {}, [name], args.episodes, batch=args.batch, workers=1,
                           conditions=[args.condition])["evaluate"]
            spec = RunSpec(args.task, (args.condition,), (name,), (42,), args.episodes, "quick",
                           checkpoints={name: str(ckpt)}, results=str(Path(tmp) / name), batch=args.batch)
            t0 = time.perf_counter()
            run(spec, workers=1, progress=False)
            wall = time.perf_counter() - t0
            print(f"{name:12s} {est:10.1f} {wall:10.1f} {est / wall:8.2f}")


if __name__ == "__main__":
    main()
