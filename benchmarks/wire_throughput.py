"""Requests per second through each wire `sfbench serve` speaks, with 1 and 4 clients, side by side.

    python benchmarks/wire_throughput.py [--policy fm_dit] [--seconds 10] [--profile quick]

The server is `sfbench serve` in its own process (one torch thread, default --max-batch), speaking
sfbench's own TCP wire (``--policy remote`` is its client) or openpi's websocket wire
(``--wire openpi``; sfbench's ``--policy openpi`` is its client, sending the keyed window as an
extra key as sfbench does) or vla-eval's (``--wire vla-eval``; ``--policy vla-eval`` is its client,
each request a new episode's first observation, so every request is one forward pass as on the other
two). All three batch concurrent clients (vla-eval's through its own dispatcher). Each client is its
own process sending act requests back to back for ``--seconds``; untrained weights of the profile's
sizes (the time does not depend on them). Prints req/s per (wire, clients) and the openpi and
vla-eval rates as fractions of the native one, measured in one run.
Run it on an idle machine.
"""
from __future__ import annotations

import argparse
import inspect
import tempfile
from pathlib import Path

import torch
from server_throughput import measure  # noqa: E402  (this script's folder is on sys.path)

import robustbench_sf  # noqa: F401
from robustbench_sf.protocol.profiles import get_profile
from robustbench_sf.registry import POLICIES
from robustbench_sf.run.remote import PolicyServer
from robustbench_sf.train.checkpoint import save_policy

MAX_BATCH = inspect.signature(PolicyServer).parameters["max_batch"].default  # `sfbench serve`'s default


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", default="fm_dit")
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--profile", default="quick")
    args = ap.parse_args()
    torch.set_num_threads(1)
    prof = get_profile(args.profile)
    cls = POLICIES.get(args.policy)
    torch.manual_seed(0)
    path = save_policy(cls(**prof.policy_overrides(cls)), Path(tempfile.mkdtemp()) / f"{args.policy}.safetensors",
                       train_meta={"image_size": prof.image_size})
    print(f"{args.policy}, profile {args.profile} ({prof.image_size} px), {args.seconds:g} s per cell, req/s")
    print(f"{'clients':>7s} {'sfbench wire':>13s} {'openpi wire':>12s} {'vla-eval wire':>14s} "
          f"{'openpi/sfbench':>15s} {'vla-eval/sfbench':>17s}")
    for n in (1, 4):
        native = measure(path, args.policy, prof.image_size, n, MAX_BATCH, args.seconds)
        openpi = measure(path, args.policy, prof.image_size, n, MAX_BATCH, args.seconds, wire="openpi")
        vla = measure(path, args.policy, prof.image_size, n, MAX_BATCH, args.seconds, wire="vla-eval")
        print(f"{n:7d} {native:13.1f} {openpi:12.1f} {vla:14.1f} {openpi / native:15.2f} {vla / native:17.2f}")


if __name__ == "__main__":
    main()
