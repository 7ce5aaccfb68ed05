"""Peak memory of `sfbench serve` under hostile requests, beside well-formed clients.

    python benchmarks/server_hostile_memory.py [--policy fm_dit] [--profile quick]

The server is `sfbench serve` in its own process, serving an untrained policy saved at the
profile's image size (so it declares that size, and its message cap follows from it). The script
reads the server's peak resident memory (``VmHWM`` in /proc/PID/status, MB) after one good
request, then sends, one after another: a 4 GB length header, the ~100 MB window that once grew a
server to 22.8 GB (uint8 (2, 4096, 4096, 3)), a window just over the cap, one at twice the
declared side, mis-shaped states, float64 and complex images, and an ndarray marker without
data; then three well-formed clients ask 10 times each while a hostile client sends mis-shaped
states beside them. Prints each refusal's one line,
the peak before and after, their ratio, and the answers the good clients got (of 30). Never
exhausts the machine: a hostile message is refused at its length header or read up to the cap.
"""
from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

import msgpack
import numpy as np
import torch

import robustbench_sf  # noqa: F401
from robustbench_sf.protocol.profiles import get_profile
from robustbench_sf.registry import POLICIES
from robustbench_sf.train.checkpoint import save_policy


def peak_mb(pid: int) -> float:
    """The process's peak resident set (VmHWM), MB."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmHWM in /proc status")


def window(n_obs: int, history: int, side: int, dtype=np.uint8, states=(None,)) -> dict:
    rng = np.random.default_rng(0)
    images = rng.integers(0, 256, (n_obs, side, side, 3)).astype(dtype)
    shape = states if states != (None,) else (n_obs, 7)
    return {"images": images, "states": rng.normal(size=shape).astype(np.float32),
            "history": rng.normal(size=(history, 7)).astype(np.float32)}


def raw_header(address: str, length: int) -> str:
    """Send only a length header; what the server answers (or that it closed the connection)."""
    host, port = address.split(":")
    with socket.create_connection((host, int(port)), timeout=10) as sock:
        sock.sendall(length.to_bytes(4, "big"))
        try:
            data = sock.recv(65536)
        except (ConnectionError, socket.timeout) as exc:
            return f"connection ended: {type(exc).__name__}"
    if not data:
        return "connection closed without reading the body"
    return msgpack.unpackb(data[4:], raw=False).get("error", "?") if len(data) > 4 else repr(data)


def call(address: str, request: dict) -> str:
    from robustbench_sf.run.remote import PolicyClient
    try:
        PolicyClient(address).call(request)
        return "answered"
    except ConnectionError as exc:  # the server refused at the length header and closed while we still sent
        return f"closed by the server mid-send ({type(exc).__name__}): refused at the length header"
    except RuntimeError as exc:
        return str(exc).splitlines()[0][:160]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", default="fm_dit")
    ap.add_argument("--profile", default="quick")
    args = ap.parse_args()
    from robustbench_sf.run.remote import PolicyClient, message_cap
    from robustbench_sf.run.wire import rng_state

    torch.manual_seed(0)
    prof = get_profile(args.profile)
    cls = POLICIES.get(args.policy)
    policy = cls(**prof.policy_overrides(cls))
    path = save_policy(policy, Path(tempfile.mkdtemp()) / f"{args.policy}.safetensors",
                       train_meta={"image_size": prof.image_size})
    proc = subprocess.Popen([sys.executable, "-m", "robustbench_sf.cli", "serve", "--policy", args.policy,
                             "--checkpoint", str(path), "--port", "0"], stdout=subprocess.PIPE, text=True,
                            env={**os.environ, "OMP_NUM_THREADS": "1"})
    try:
        address = proc.stdout.readline().split()[-1]
        meta = PolicyClient(address).call({"cmd": "hello", "protocol": 1})["metadata"]
        cap = message_cap(meta)
        t, h, side = policy.n_obs_steps, policy.history_steps, prof.image_size
        good = {"cmd": "act", "window": window(t, h, side), "rng": rng_state(np.random.default_rng(0)),
                "episode": "g"}
        assert call(address, good) == "answered"
        before = peak_mb(proc.pid)
        over = int(np.ceil(np.sqrt((cap + 1) / (3 * t))))  # the smallest square window over the cap
        cases = [
            ("4 GB length header", lambda: raw_header(address, 2 ** 32 - 1)),
            ("uint8 (2, 4096, 4096, 3), ~100 MB", lambda: call(address, {**good, "window": window(2, h, 4096)})),
            (f"uint8 ({t}, {over}, {over}, 3), just over the cap", lambda: call(
                address, {**good, "window": window(t, h, over)})),
            ("uint8 at 2x the declared side", lambda: call(address, {**good, "window": window(t, h, 2 * side)})),
            ("states of shape (3,)", lambda: call(address, {**good, "window": window(t, h, side, states=(3,))})),
            ("float64 images", lambda: call(address, {**good, "window": window(t, h, side, np.float64)})),
            ("complex images", lambda: call(address, {**good, "window": window(t, h, side, np.complex64)})),
            ("ndarray marker without data", lambda: call(address, {**good, "window": {
                "images": {"__ndarray__": True, "dtype": "|u1", "shape": [1, 2]}}})),
        ]
        print(f"serve {args.policy} ({args.profile}, {side} px, {t} frames): message cap {cap / 1e6:.2f} MB")
        for name, send in cases:
            print(f"  {name:42s} -> {send()}")
        answers, stop = [0, 0, 0], threading.Event()

        def good_client(i: int) -> None:
            from robustbench_sf.policies.remote import RemotePolicy
            client = RemotePolicy(address)
            for k in range(10):
                rng = np.random.default_rng(k)
                chunk = client.act(window(t, h, side), rng)
                answers[i] += chunk.shape[-1] == 7

        def hostile_client() -> None:
            bad = {**good, "window": window(t, h, side, states=(3,))}
            while not stop.is_set():
                call(address, bad)

        attacker = threading.Thread(target=hostile_client, daemon=True)
        attacker.start()
        threads = [threading.Thread(target=good_client, args=(i,)) for i in range(3)]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
        stop.set()
        after = peak_mb(proc.pid)
        print(f"well-formed clients beside a hostile one: {sum(answers)} of 30 answered")
        print(f"server peak RSS (VmHWM): {before:.0f} MB after one good request, {after:.0f} MB after every "
              f"hostile case; ratio {after / before:.2f}")
    finally:
        proc.kill()
        proc.wait()


if __name__ == "__main__":
    main()
