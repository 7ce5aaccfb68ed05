"""The policy server protocol: a policy runs in its own process (its own venv, its own torch) and
sfbench talks to it over TCP. ``serve(policy, port)`` serves any object with the ``Policy``
interface; ``PolicyClient`` is what the ``remote`` adapter uses.

Wire format (language neutral): every message is a 4-byte big-endian length, then a msgpack map.
numpy arrays travel as maps ``{"__ndarray__": true, "dtype": "<u1", "shape": [...], "data": bytes}``
(C order). Requests and replies:

    {"cmd": "hello", "protocol": 1}       -> {"ok": true, "metadata": {...}}
    {"cmd": "reset", "episode": ID}         -> {"ok": true}
    {"cmd": "pad", "state": (7,) float32, "episode": ID}
                                            -> {"ok": true, "action": (7,)}  (history padding at start)
    {"cmd": "act", "window": {images, states, history, instruction}, "rng": STATE, "episode": ID}
                                            -> {"ok": true, "chunk": (T_p, 7) float32, "rng": STATE}
    any failure                             -> {"ok": false, "error": "one line"}

``episode`` (optional; a string the client picks at each reset) gives every episode its own policy
state: a policy that keeps state between calls (``Kind.batches`` False) is copied per episode at
its reset, so concurrent clients never see each other's ``reset()``; a stateless batching policy
is shared, and concurrent ``act`` requests are answered together by one ``act_batch`` call (up to
``max_batch`` windows, gathered for at most ``max_wait_s``): one forward pass per round of clients.

``metadata``: name, checkpoint (an id for the weights, e.g. their hash; records are keyed by it),
n_obs_steps, history_steps, horizon, n_action_steps, image_size (pixels, or null), action_dim,
state_dim. ``STATE`` is the episode's numpy PCG64 generator state as a JSON string: the server acts
with exactly the random stream an in-process policy would get and sends the advanced state back,
so remote and in-process records are identical (a server that draws no numpy randomness returns it
unchanged).
"""
from __future__ import annotations

import copy
import socket
import threading
import time
from collections import OrderedDict
from contextlib import nullcontext

import msgpack
import numpy as np

from robustbench_sf.errors import SfbenchError
from robustbench_sf.run.act_batcher import ActBatcher
from robustbench_sf.run.wire import (  # noqa: F401  (re-exported: adapters and plugins import them from here)
    _HEADER,
    HTTP_REFUSAL,
    MAX_BATCH,
    PROTOCOL,
    ForeignProtocol,
    TooLarge,
    _decode,
    _encode,
    check_max_batch,
    check_window,
    message_cap,
    metadata_of,
    recv,
    rng_from_state,
    rng_state,
    send,
    validate_metadata,
)


class PolicyServer:
    """Serves ``policy`` on ``host:port`` (port 0: any free one, see ``address``), one thread per
    connection. A stateful policy gets one copy per episode id (at most ``max_episodes``, the
    oldest dropped); a batching one answers concurrent ``act`` requests in one ``act_batch``
    (``max_batch`` 1: one request at a time)."""

    def __init__(self, policy, host: str = "127.0.0.1", port: int = 0, checkpoint: str = "none",
                 max_batch: int = 16, max_wait_s: float = 0.002, max_episodes: int = 256):
        from robustbench_sf.api import kind_of
        from robustbench_sf.util import inputs

        self.policy, self.meta = policy, metadata_of(policy, checkpoint)
        self.lock = threading.Lock()
        self.shared = kind_of(policy).batches  # stateless: one object serves every episode
        if not self.shared:
            try:  # a stateful policy gets one copy per episode: one that cannot be copied is refused now
                copy.deepcopy(policy)
            except Exception as exc:  # noqa: BLE001  (whatever the object's copy raises)
                raise SfbenchError(
                    f"policy '{policy.name}' keeps per-episode state (Kind.batches is false), so the server "
                    f"copies it per episode, and it cannot be copied ({type(exc).__name__}: {exc}); give it a "
                    "__deepcopy__ (e.g. one that opens its own connection), or set batches = True if it keeps "
                    "no per-episode state") from None
        check_max_batch(max_batch)
        self.max_batch, self.max_wait_s, self.max_episodes = int(max_batch), float(max_wait_s), max_episodes
        self.max_bytes = message_cap(self.meta)
        self.episodes: OrderedDict[str, object] = OrderedDict()
        try:
            self.sock = socket.create_server((host, inputs.port(port)))
        except OSError as exc:
            raise SfbenchError(f"cannot serve on {host}:{port}: {exc.strerror or exc}") from None
        self.address = "%s:%d" % self.sock.getsockname()[:2]
        self.batcher = ActBatcher(policy, self.max_batch, self.max_wait_s, self.lock) \
            if self.shared and self.max_batch > 1 else None

    def serve_forever(self) -> None:
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                if getattr(self, "_closed", False):  # shutdown(): stop accepting, quietly
                    return
                raise
            threading.Thread(target=self._handle, args=(conn,), daemon=True).start()

    def shutdown(self) -> None:
        """Stop accepting connections (those open finish on their own daemon threads)."""
        self._closed = True
        self.sock.close()

    def start(self) -> "PolicyServer":
        """Serve from a daemon thread (for tests and notebooks)."""
        threading.Thread(target=self.serve_forever, daemon=True).start()
        return self

    def _handle(self, conn: socket.socket) -> None:
        import sys

        with conn:
            while True:
                try:
                    msg = recv(conn, self.max_bytes)
                except ForeignProtocol as exc:
                    print(f"sfbench serve: a client spoke HTTP ({exc}...), refused: this server speaks sfbench's "
                          "own protocol", file=sys.stderr, flush=True)
                    try:
                        conn.sendall(HTTP_REFUSAL)
                    except OSError:
                        pass
                    return
                except TooLarge as exc:
                    try:
                        send(conn, {"ok": False, "error": str(exc)})
                    except OSError:
                        pass
                    return  # the rest of that message is never read: the connection ends
                except ValueError as exc:  # framed, but not a valid message: this request fails alone
                    msg = {"cmd": "__invalid__", "error": str(exc)}
                except (ConnectionError, OSError):
                    return
                try:
                    reply = self._answer(msg)
                except Exception as exc:  # noqa: BLE001  (the client records it as the episode's fault)
                    reply = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
                try:
                    send(conn, reply)
                except OSError:
                    return

    def _episode_policy(self, episode, fresh: bool = False):
        """The policy object of ``episode`` (a copy per episode for a stateful policy)."""
        if self.shared or episode is None:
            return self.policy
        key = str(episode)
        with self.lock:
            if fresh or key not in self.episodes:
                self.episodes[key] = copy.deepcopy(self.policy)
                while len(self.episodes) > self.max_episodes:
                    self.episodes.popitem(last=False)
            self.episodes.move_to_end(key)
            return self.episodes[key]

    def _answer(self, msg: dict) -> dict:
        cmd = msg.get("cmd")
        if cmd == "__invalid__":
            return {"ok": False, "error": msg["error"]}
        if cmd == "hello":
            if msg.get("protocol") != PROTOCOL:
                return {"ok": False, "error": f"protocol {msg.get('protocol')} asked, this server speaks {PROTOCOL}"}
            return {"ok": True, "metadata": self.meta}
        episode = msg.get("episode")
        if cmd == "reset":
            policy = self._episode_policy(episode, fresh=True)
            with self._guard(policy):
                policy.reset()
            return {"ok": True}
        if cmd == "pad":
            policy = self._episode_policy(episode)
            with self._guard(policy):
                return {"ok": True, "action": np.asarray(policy.pad_action(msg["state"]), dtype=np.float32)}
        if cmd == "act":
            window = check_window(msg.get("window"), self.meta)  # a malformed request fails alone
            if not isinstance(msg.get("rng"), str):
                raise ValueError("act needs the episode's rng state (a string)")
            rng = rng_from_state(msg["rng"])
            if self.batcher is not None:
                chunk = self.batcher.act(window, rng)
            else:
                policy = self._episode_policy(episode)
                with self._guard(policy):
                    chunk = policy.act(window, rng)
            return {"ok": True, "chunk": np.asarray(chunk, dtype=np.float32), "rng": rng_state(rng)}
        return {"ok": False, "error": f"unknown command {cmd!r}"}

    def _guard(self, policy):
        """The shared policy answers one request at a time; an episode's own copy needs no lock."""
        return self.lock if policy is self.policy else nullcontext()


class PolicyClient:
    """One connection to a policy server; every call (and the handshake, connection included)
    finishes within ``timeout`` seconds or raises TimeoutError, however the server drips its bytes;
    after a timeout or a broken connection the next call reconnects (a late reply can never be
    taken for the answer to a later request)."""

    def __init__(self, address: str, timeout: float = 60.0):
        host, _, port = address.rpartition(":")
        if not host or not port.isdigit():
            raise ValueError(f"--address must be HOST:PORT, got {address!r}")
        self.address, self.timeout, self._host, self._port = address, float(timeout), host, int(port)
        self.sock: socket.socket | None = None
        self._handshake_deadline: float | None = time.monotonic() + self.timeout  # connect + hello together
        self._connect(self._handshake_deadline)

    def _connect(self, deadline: float) -> None:
        try:
            self.sock = socket.create_connection((self._host, self._port), timeout=max(deadline - time.monotonic(),
                                                                                        0.001))
        except OSError as exc:
            raise ConnectionError(f"no policy server at {self.address}: {exc.strerror or exc}") from None

    def _recv_exact(self, n: int, deadline: float) -> bytes:
        buf = bytearray()
        while len(buf) < n:
            left = deadline - time.monotonic()
            if left <= 0:
                raise socket.timeout
            self.sock.settimeout(left)
            part = self.sock.recv(n - len(buf))
            if not part:
                raise ConnectionError("the policy server closed the connection")
            buf += part
        return bytes(buf)

    def call(self, message: dict, deadline: float | None = None) -> dict:
        deadline = deadline or time.monotonic() + self.timeout
        if self.sock is None:
            self._connect(deadline)
        try:
            self.sock.settimeout(max(deadline - time.monotonic(), 0.001))
            send(self.sock, message)
            (n,) = _HEADER.unpack(self._recv_exact(_HEADER.size, deadline))
            reply = msgpack.unpackb(self._recv_exact(n, deadline), object_hook=_decode, raw=False)
        except (socket.timeout, TimeoutError):
            self.close()
            raise TimeoutError(f"policy server {self.address} did not answer {message.get('cmd')!r} within "
                               f"{self.timeout:g} s") from None
        except (ConnectionError, OSError):
            self.close()
            raise
        if not reply.get("ok"):
            raise RuntimeError(f"policy server {self.address}: {reply.get('error')}")
        return reply

    def hello(self) -> dict:
        deadline, self._handshake_deadline = self._handshake_deadline, None
        meta = self.call({"cmd": "hello", "protocol": PROTOCOL}, deadline)["metadata"]
        validate_metadata(meta)
        return meta

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None
