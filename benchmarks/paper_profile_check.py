"""The `paper` profile end to end on a GPU, small: demos -> a few epochs -> 10 evaluated episodes.

    python benchmarks/paper_profile_check.py --device cuda [--policy fm_dit] [--demos 10] [--epochs 2]
    python benchmarks/paper_profile_check.py --device cpu --profile test     # the same path, in seconds

The full paper profile (448 px, 99 demos, 100 epochs, 8 frames, ResNet18, 3 x 50 episodes) cannot
run on a CPU; this script checks that its code path works on CUDA and prints what each stage cost,
from which the full run's cost scales (training time is linear in epochs x demos, evaluation in
episodes). Everything goes under --out (default: a fresh temporary directory).
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import robustbench_sf  # noqa: F401  (MUJOCO_GL=egl)
from robustbench_sf.protocol.profiles import get_profile
from robustbench_sf.run.runner import RunSpec, run
from robustbench_sf.store.results import ResultsStore
from robustbench_sf.train.demos import generate_demos
from robustbench_sf.train.training import train_policy


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--profile", default="paper")
    ap.add_argument("--task", default="close_box")
    ap.add_argument("--policy", default="fm_dit")
    ap.add_argument("--demos", type=int, default=10)
    ap.add_argument("--epochs", type=int, default=2)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--batch", type=int, default=10)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    prof = get_profile(args.profile)
    out = Path(args.out or tempfile.mkdtemp(prefix="sfbench_paper_"))
    times = {}
    t = time.perf_counter()
    data = out / "demos"
    if not (data / "meta.json").exists():
        generate_demos(args.task, args.demos, data, image_size=prof.image_size, progress=False)
    times["demos"] = time.perf_counter() - t
    t = time.perf_counter()
    ckpt = train_policy(args.policy, args.task, args.profile, epochs=args.epochs, device=args.device,
                        out=out / f"{args.policy}.safetensors", data=data, progress=False)
    times["train"] = time.perf_counter() - t
    t = time.perf_counter()
    spec = RunSpec(args.task, ("level0",), (args.policy,), seeds=(42,), episodes=args.episodes,
                   profile=args.profile, checkpoints={args.policy: str(ckpt)}, results=str(out / "runs"),
                   batch=args.batch, device=args.device)
    summary = run(spec, progress=False)
    times["evaluate"] = time.perf_counter() - t
    frame = ResultsStore(out / "runs").read()
    print(f"{args.profile} profile ({prof.image_size} px, {prof.encoder}), {args.policy} on {args.task}, "
          f"device {args.device}")
    print(f"  demos    {times['demos']:8.1f} s  ({args.demos} expert episodes)")
    print(f"  train    {times['train']:8.1f} s  ({args.epochs} epochs on {args.demos} demos)")
    print(f"  evaluate {times['evaluate']:8.1f} s  ({summary['ran']} episodes, --batch {args.batch}, "
          f"success {100 * frame['success'].mean():.0f} %, act() {frame['infer_ms_mean'].median():.1f} ms median)")
    full_train = times["train"] * (prof.epochs / args.epochs) * (prof.n_demos / args.demos)
    full_eval = times["evaluate"] / max(summary["ran"], 1) * prof.eval_episodes * len(prof.eval_seeds) * 8
    print(f"  scaled to the full profile: training ~{full_train / 3600:.1f} h per policy, evaluation "
          f"~{full_eval / 3600:.1f} h per policy for the eight main conditions")
    print(f"  files under {out}")


if __name__ == "__main__":
    main()
