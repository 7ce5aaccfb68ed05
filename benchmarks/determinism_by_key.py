"""Is a record a function of its key? The same episode keys of a trained checkpoint, whole episodes,
run at --batch 1, at --batch 10, and in other block compositions (blocks of 4 and 7, so every
episode has other neighbours and some neighbours end early); every record's trajectory digest,
success and steps must agree.

    python benchmarks/determinism_by_key.py --task push_cube --policy a2a_blind \\
        --checkpoint checkpoints/push_cube/a2a_blind_quick.safetensors --episodes 10
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from robustbench_sf.run.runner import RunSpec, run
from robustbench_sf.store.results import ResultsStore

SAME = ["seed", "episode", "success", "steps", "failure", "actions_digest", "scene_fingerprint"]


def legacy_rows() -> None:
    """Before record format 3: the network saw as many rows as episodes asked (1 at --batch 1, the
    block's unfinished episodes otherwise), so BLAS summed in a shape-dependent order."""
    import numpy as np
    import torch

    from robustbench_sf.policies.torch_policy import TorchPolicy

    @torch.no_grad()
    def act_batch(self, windows, rngs):
        keys = ("images", "states", "history")
        group = [{k: np.asarray(w[k]) for k in keys} for w in windows]
        return self._sample(group, [self._generator(r) for r in rngs])

    TorchPolicy.act_batch = act_batch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="push_cube")
    ap.add_argument("--policy", default="a2a_blind")
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--condition", default="level0")
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=42)
    ap.add_argument("--profile", default="quick")
    ap.add_argument("--legacy", action="store_true", help="as before record format 3 (rows as asked), in-process")
    args = ap.parse_args()
    if args.legacy:
        legacy_rows()
    root = Path(tempfile.mkdtemp(prefix="sfdet"))
    frames = {}
    for batch in (1, 10, 4, 7):
        spec = RunSpec(args.task, (args.condition,), (args.policy,), seeds=(args.seed,), episodes=args.episodes,
                       profile=args.profile, checkpoints={args.policy: args.checkpoint},
                       results=str(root / f"b{batch}"), batch=batch)
        t0 = time.perf_counter()
        run(spec, workers=1, progress=False, isolate=not args.legacy)
        frame = ResultsStore(spec.results).read().sort_values("episode")[SAME + ["batch"]].reset_index(drop=True)
        frames[batch] = frame
        print(f"--batch {batch:2d}: {len(frame)} episodes in {time.perf_counter() - t0:.0f} s, success "
              f"{int(frame['success'].sum())}/{len(frame)}, steps {frame['steps'].min()}-{frame['steps'].max()}, "
              f"lockstep blocks {sorted(set(frame['batch']))}")
    ref = frames[1][SAME]
    for batch, frame in frames.items():
        same = (frame[SAME] == ref).all(axis=1)
        print(f"--batch {batch:2d} vs --batch 1: {int(same.sum())}/{len(ref)} records identical "
              f"(trajectory digest, success, steps, scene fingerprint)")


if __name__ == "__main__":
    main()
