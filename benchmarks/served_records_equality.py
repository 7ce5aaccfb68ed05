"""An sfbench policy served over each wire gives the in-process run's records, key by key.

    python benchmarks/served_records_equality.py [--task push_cube] [--episodes 20] [--seeds 42,43,44]
                                                 [--policy fm_dit] [--checkpoint FILE] [--profile test]
                                                 [--store DIR]

Runs the same policy five ways on the same scene keys (seeds x episodes; 60 by default):
in process; behind `sfbench serve`'s own TCP wire (``--policy remote``); behind
`sfbench serve --wire openpi` (``--policy openpi``, openpi's websocket + msgpack_numpy framing);
behind `sfbench serve --wire vla-eval` (vla-eval's own ``PredictModelServer``) driven by sfbench's
``--policy vla-eval`` client and by vla-eval's own orchestrator on sfbench's benchmark
(``vla_eval_benchmark.SfbenchBenchmark``, one episode at a time). sfbench's clients pass the
episode's keyed noise stream as an extra key (the benchmark names the episode's key), so a served
policy draws what the in-process one draws. ``--workers`` clients run at once, so a batching
policy's requests share forward passes on the server. Prints, per wire, how many keys agree on
success, steps and the actions digest (the whole executed trajectory), and the first key that
differs if any. Without ``--checkpoint`` an untrained policy of the profile's sizes is saved and
used (equality does not depend on the weights). Exits 1 when any key differs.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import torch

import robustbench_sf  # noqa: F401  (MUJOCO_GL=egl)
from robustbench_sf.protocol.profiles import get_profile
from robustbench_sf.registry import POLICIES
from robustbench_sf.run.runner import RunSpec, run
from robustbench_sf.store.results import ResultsStore
from robustbench_sf.train.checkpoint import file_hash, load_policy, save_policy

FIELDS = ["seed", "episode", "success", "steps", "actions_digest"]


def records(root: Path):
    return ResultsStore(root).read().sort_values(["seed", "episode"])[FIELDS].reset_index(drop=True)


CLIENT = {"sfbench": "remote", "openpi": "openpi", "vla-eval": "vla-eval"}
"""sfbench's client of each wire."""


def serving(wire: str, policy, checkpoint: str):
    """A server of ``wire`` for ``policy`` in this process (``address``, ``shutdown()``)."""
    if wire == "sfbench":
        from robustbench_sf.run.remote import PolicyServer
        return PolicyServer(policy, checkpoint=checkpoint).start()
    if wire == "openpi":
        from robustbench_sf.run.openpi_wire import OpenpiServer
        return OpenpiServer(policy, checkpoint=checkpoint).start()
    from robustbench_sf.run.vla_eval_server import VlaEvalServerThread
    return VlaEvalServerThread(policy, checkpoint=checkpoint)


def orchestrate(address: str, results: Path, args, seeds) -> None:
    """vla-eval's own orchestrator on sfbench's benchmark, the episodes' records into ``results``."""
    import asyncio

    from vla_eval.orchestrator import Orchestrator
    config = {"server": {"url": address}, "render": "cpu", "output_dir": str(results / "vla_eval_out"),
              "benchmarks": [{"benchmark": "robustbench_sf.run.vla_eval_benchmark:SfbenchBenchmark",
                              "episodes_per_task": args.episodes,
                              "params": {"task": args.task, "conditions": ["level0"], "seeds": list(seeds),
                                         "profile": args.profile, "results": str(results)}}]}
    summaries = asyncio.run(Orchestrator(config, no_save=True).run())
    if not summaries or summaries[0].get("partial"):
        raise RuntimeError(f"vla-eval's orchestrator did not finish: {summaries}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="push_cube")
    ap.add_argument("--episodes", type=int, default=20, help="episodes per seed")
    ap.add_argument("--seeds", default="42,43,44")
    ap.add_argument("--policy", default="fm_dit")
    ap.add_argument("--checkpoint", type=Path)
    ap.add_argument("--profile", default="test")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--store", type=Path, help="where the three runs' records go (a rerun resumes them) "
                    "[default: a new temporary directory]")
    args = ap.parse_args()
    tmp = args.store or Path(tempfile.mkdtemp(prefix="sfbench-equality-"))
    tmp.mkdir(parents=True, exist_ok=True)
    ckpt = args.checkpoint or (tmp / f"{args.policy}.safetensors" if (tmp / f"{args.policy}.safetensors").is_file()
                               else None)
    if ckpt is None:
        torch.manual_seed(0)
        prof = get_profile(args.profile)
        cls = POLICIES.get(args.policy)
        ckpt = save_policy(cls(**prof.policy_overrides(cls)), tmp / f"{args.policy}.safetensors",
                           train_meta={"image_size": prof.image_size, "task": args.task})
    seeds = tuple(int(s) for s in args.seeds.split(","))
    common = dict(task=args.task, conditions=("level0",), seeds=seeds, episodes=args.episodes, profile=args.profile)
    run(RunSpec(policies=(args.policy,), checkpoints={args.policy: str(ckpt)}, results=str(tmp / "local"), **common),
        workers=args.workers)
    base = records(tmp / "local")
    failed = False
    for wire in ("sfbench", "openpi", "vla-eval", "vla-eval-benchmark"):
        server = serving(wire, load_policy(ckpt), file_hash(ckpt))
        try:
            if wire == "vla-eval-benchmark":
                orchestrate(server.address, tmp / wire, args, seeds)
            else:
                run(RunSpec(policies=(CLIENT[wire],), checkpoints={CLIENT[wire]: server.address},
                            results=str(tmp / wire), **common), workers=args.workers)
        finally:
            server.shutdown()
        got = records(tmp / wire)
        same = (base == got).all(axis=1) if len(got) == len(base) else None
        n = int(same.sum()) if same is not None else 0
        print(f"{wire:18s}: {n} of {len(base)} keys equal the in-process records (success, steps, actions digest)")
        if n != len(base):
            failed = True
            first = base[~same].iloc[0] if same is not None else None
            print(f"  first difference: {dict(first) if first is not None else 'different key sets'}")
    successes = int(base["success"].sum())
    print(f"{args.policy} on {args.task}, {len(base)} keys ({len(seeds)} seeds x {args.episodes}); "
          f"in-process success {successes}/{len(base)}; checkpoint {file_hash(ckpt)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
