"""The policy server protocol: a policy runs in its own process (its own venv, its own torch) and
sfbench talks to it over TCP. ``serve(policy, port)`` serves any object with the ``Policy``
interface; ``PolicyClient`` is what the ``remote`` adapter uses.

Wire format (language neutral): every message is a 4-byte big-endian length, then a msgpack map.
numpy arrays travel as maps ``{"__ndarray__": true, "dtype": "<u1", "shape": [...], "data": bytes}``
(C order). Requests and replies:

    {"cmd": "hello", "protocol": 1}       -> {"ok": true, "metadata": {...}}
    {"cmd": "reset"}                        -> {"ok": true}
    {"cmd": "pad", "state": (7,) float32}   -> {"ok": true, "action": (7,)}  (history padding at start)
    {"cmd": "act", "window": {images, states, history}, "rng": STATE}
                                            -> {"ok": true, "chunk": (T_p, 7) float32, "rng": STATE}
    any failure                             -> {"ok": false, "error": "one line"}

``metadata``: name, checkpoint (an id for the weights, e.g. their hash; records are keyed by it),
n_obs_steps, history_steps, horizon, n_action_steps, image_size (pixels, or null), action_dim,
state_dim. ``STATE`` is the episode's numpy PCG64 generator state as a JSON string: the server acts
with exactly the random stream an in-process policy would get and sends the advanced state back,
so remote and in-process records are identical (a server that draws no numpy randomness returns it
unchanged).
"""
from __future__ import annotations

import json
import socket
import struct
import threading

import msgpack
import numpy as np

from robustbench_sf.api import ACTION_DIM, STATE_DIM
from robustbench_sf.errors import SfbenchError

PROTOCOL = 1
_HEADER = struct.Struct(">I")


def _encode(obj):
    if isinstance(obj, np.ndarray):
        arr = np.ascontiguousarray(obj)
        return {"__ndarray__": True, "dtype": arr.dtype.str, "shape": list(arr.shape), "data": arr.tobytes()}
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"cannot send {type(obj).__name__}")


def _decode(obj):
    if obj.get("__ndarray__"):
        return np.frombuffer(obj["data"], dtype=np.dtype(obj["dtype"])).reshape(obj["shape"]).copy()  # writable
    return obj


def send(sock: socket.socket, message: dict) -> None:
    payload = msgpack.packb(message, default=_encode, use_bin_type=True)
    sock.sendall(_HEADER.pack(len(payload)) + payload)


def _recv_exact(sock: socket.socket, n: int) -> bytes:
    buf = bytearray()
    while len(buf) < n:
        part = sock.recv(n - len(buf))
        if not part:
            raise ConnectionError("the policy server closed the connection")
        buf += part
    return bytes(buf)


def recv(sock: socket.socket) -> dict:
    (n,) = _HEADER.unpack(_recv_exact(sock, _HEADER.size))
    return msgpack.unpackb(_recv_exact(sock, n), object_hook=_decode, raw=False)


def rng_state(rng: np.random.Generator) -> str:
    return json.dumps(rng.bit_generator.state)


def rng_from_state(state: str) -> np.random.Generator:
    bit = np.random.PCG64()
    bit.state = json.loads(state)
    return np.random.Generator(bit)


def metadata_of(policy, checkpoint: str = "none") -> dict:
    meta = getattr(policy, "train_meta", {}) or {}
    return {"name": policy.name, "checkpoint": checkpoint, "n_obs_steps": int(policy.n_obs_steps),
            "history_steps": int(policy.history_steps), "horizon": int(policy.horizon),
            "n_action_steps": int(policy.n_action_steps), "image_size": meta.get("image_size"),
            "action_dim": ACTION_DIM, "state_dim": STATE_DIM}


def validate_metadata(meta: dict) -> None:
    """ValueError (one line) unless the served policy fits the runner's contract."""
    from robustbench_sf.conditions import NAME_PATTERN

    if not isinstance(meta.get("name"), str) or not NAME_PATTERN.match(meta["name"]):
        raise ValueError(f"the policy server's name {meta.get('name')!r} is not a valid record name")
    if not isinstance(meta.get("checkpoint"), str) or not NAME_PATTERN.match(meta["checkpoint"]):
        raise ValueError(f"the policy server's checkpoint id {meta.get('checkpoint')!r} is not a valid id "
                         f"(letters, digits and _ . -, at most 64; it becomes a directory name)")
    if meta.get("action_dim") != ACTION_DIM or meta.get("state_dim") != STATE_DIM:
        raise ValueError(f"the policy server speaks action_dim {meta.get('action_dim')}, state_dim "
                         f"{meta.get('state_dim')}; sfbench needs {ACTION_DIM} and {STATE_DIM}")
    for key in ("n_obs_steps", "history_steps", "horizon", "n_action_steps"):
        if not isinstance(meta.get(key), int) or meta[key] < 1:
            raise ValueError(f"the policy server's {key} must be a positive integer, got {meta.get(key)!r}")
    if meta["n_action_steps"] > meta["horizon"]:
        raise ValueError("the policy server executes more actions per chunk than it predicts")
    size = meta.get("image_size")
    if size is not None and (not isinstance(size, int) or not 16 <= size <= 1024):
        raise ValueError(f"the policy server's image_size must be 16-1024 px or null, got {size!r}")


class PolicyServer:
    """Serves ``policy`` on ``host:port`` (port 0: any free one, see ``address``), one thread per
    connection, one request at a time across them (the policy object is shared)."""

    def __init__(self, policy, host: str = "127.0.0.1", port: int = 0, checkpoint: str = "none"):
        self.policy, self.meta = policy, metadata_of(policy, checkpoint)
        from robustbench_sf import inputs

        self.lock = threading.Lock()
        try:
            self.sock = socket.create_server((host, inputs.port(port)))
        except OSError as exc:
            raise SfbenchError(f"cannot serve on {host}:{port}: {exc.strerror or exc}") from None
        self.address = "%s:%d" % self.sock.getsockname()[:2]

    def serve_forever(self) -> None:
        while True:
            conn, _ = self.sock.accept()
            threading.Thread(target=self._handle, args=(conn,), daemon=True).start()

    def start(self) -> "PolicyServer":
        """Serve from a daemon thread (for tests and notebooks)."""
        threading.Thread(target=self.serve_forever, daemon=True).start()
        return self

    def _handle(self, conn: socket.socket) -> None:
        with conn:
            while True:
                try:
                    msg = recv(conn)
                except (ConnectionError, OSError):
                    return
                try:
                    reply = self._answer(msg)
                except Exception as exc:  # noqa: BLE001  (the client records it as the episode's fault)
                    reply = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
                send(conn, reply)

    def _answer(self, msg: dict) -> dict:
        cmd = msg.get("cmd")
        if cmd == "hello":
            if msg.get("protocol") != PROTOCOL:
                return {"ok": False, "error": f"protocol {msg.get('protocol')} asked, this server speaks {PROTOCOL}"}
            return {"ok": True, "metadata": self.meta}
        with self.lock:
            if cmd == "reset":
                self.policy.reset()
                return {"ok": True}
            if cmd == "pad":
                return {"ok": True, "action": np.asarray(self.policy.pad_action(msg["state"]), dtype=np.float32)}
            if cmd == "act":
                rng = rng_from_state(msg["rng"])
                chunk = np.asarray(self.policy.act(msg["window"], rng), dtype=np.float32)
                return {"ok": True, "chunk": chunk, "rng": rng_state(rng)}
        return {"ok": False, "error": f"unknown command {cmd!r}"}


class PolicyClient:
    """One connection to a policy server; every call waits at most ``timeout`` seconds."""

    def __init__(self, address: str, timeout: float = 60.0):
        host, _, port = address.rpartition(":")
        if not host or not port.isdigit():
            raise ValueError(f"--address must be HOST:PORT, got {address!r}")
        try:
            self.sock = socket.create_connection((host, int(port)), timeout=timeout)
        except OSError as exc:
            raise ConnectionError(f"no policy server at {address}: {exc.strerror or exc}") from None
        self.address = address

    def call(self, message: dict) -> dict:
        send(self.sock, message)
        reply = recv(self.sock)
        if not reply.get("ok"):
            raise RuntimeError(f"policy server {self.address}: {reply.get('error')}")
        return reply

    def hello(self) -> dict:
        meta = self.call({"cmd": "hello", "protocol": PROTOCOL})["metadata"]
        validate_metadata(meta)
        return meta

    def close(self) -> None:
        self.sock.close()
