"""``--policy vla-eval --address ws://HOST:PORT``: a policy behind a vla-eval model server (their
``PredictModelServer`` or any ``ModelServer``, served by ``vla_eval.model_servers.serve``).

vla-eval's wire: a websocket; every message is msgpack ``{type, payload, seq, timestamp}``; the
client says HELLO and the server answers HELLO; then per episode EPISODE_START, one OBSERVATION
per control step answered by an ACTION (or an ERROR), and EPISODE_END. Arrays travel as
``{"__ndarray__": true, "data", "dtype", "shape"}`` (images may come PNG/JPEG-encoded; this client
sends them raw, which vla-eval's decoder reads).

The mapping, declared once here: an observation is vla-eval's convention
``{"images": {CAMERA: (H, W, 3) uint8}, "state": (7,) float32, "task_description": str}`` with the
task's camera name and sfbench's state (end-effector position m, rotation vector rad, gripper
width); the reply's ``"actions"`` is one action (7,) or a chunk (k, 7) of which the first row is
executed, so the client asks once per control step (a chunking server buffers on its side, as
vla-eval's own harness expects). Actions are taken as sfbench's (absolute end-effector pose,
rotation vector and gripper command), or as deltas from the observed pose with ``?actions=delta``
in the address (``robustbench_sf.policies.websocket_policy``). Records go under ``remote-vla-eval`` with checkpoint id
``vla-eval-<hash of the server's HELLO payload>`` (the same server, the same rows). A server that
declares ``noise: keyed`` in its HELLO's ``observation_params`` (``sfbench serve --wire vla-eval``)
gets the episode's noise stream in EPISODE_START's task (``RNG_FIELD``) and draws from it, so its
records equal an in-process run's; any other server's noise is its own, and its records'
checkpoint id ends in ``:server-noise``.
"""
from __future__ import annotations

import hashlib
import json
import time
from typing import ClassVar

import msgpack
import numpy as np

from robustbench_sf.policies.websocket_policy import WebsocketPolicy
from robustbench_sf.registry import POLICIES
from robustbench_sf.run.remote import validate_metadata
from robustbench_sf.run.wire import RNG_FIELD, rng_state

PROTOCOL_VERSION = 1
"""vla-eval's wire protocol version (``vla_eval.protocol.messages.PROTOCOL_VERSION``)."""
CAMERA = "front"
"""The camera name observations carry (the built-in tasks' camera)."""
MAX_REPLY_BYTES = 1 << 24
"""The longest reply read (16 MB): an action chunk is a few hundred bytes."""
_DTYPES = frozenset("biuf")


def _encode(obj):
    if isinstance(obj, np.ndarray):
        return {"__ndarray__": True, "data": obj.tobytes(), "dtype": obj.dtype.str, "shape": list(obj.shape)}
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def _decode(obj):
    if isinstance(obj, dict) and obj.get("__ndarray__") is True:
        dtype = np.dtype(obj.get("dtype"))
        if dtype.kind not in _DTYPES or not isinstance(obj.get("data"), bytes):
            raise ValueError(f"the vla-eval server sent a malformed array ({dtype})")
        return np.frombuffer(obj["data"], dtype=dtype).reshape(obj["shape"]).copy()
    return obj


def pack(kind: str, payload: dict, seq: int) -> bytes:
    return msgpack.packb({"type": kind, "payload": payload, "seq": seq, "timestamp": time.time()},
                         default=_encode, use_bin_type=True)


def unpack(data: bytes) -> tuple[str, dict]:
    """(type, payload) of one message; ValueError for anything that is not one."""
    if not isinstance(data, bytes) or len(data) > MAX_REPLY_BYTES:
        raise ValueError("the vla-eval server sent a message that is not binary msgpack, or over 16 MB")
    msg = msgpack.unpackb(data, object_hook=_decode, raw=False)
    if not isinstance(msg, dict) or not isinstance(msg.get("type"), str) or not isinstance(msg.get("payload"), dict):
        raise ValueError("the vla-eval server sent a message without a type and a payload")
    return msg["type"], msg["payload"]


def identity(hello: dict) -> dict:
    """What the runner keys records by, from the server's HELLO payload: one frame, one action;
    ``noise`` "keyed" when the server declares it draws the episode's stream (``sfbench serve``)."""
    text = json.dumps(hello, sort_keys=True, default=str)
    params = hello.get("observation_params") if isinstance(hello.get("observation_params"), dict) else {}
    return {"name": "vla-eval", "checkpoint": "vla-eval-" + hashlib.sha256(text.encode()).hexdigest()[:16],
            "n_obs_steps": 1, "history_steps": 1, "horizon": 1, "n_action_steps": 1, "image_size": None,
            "action_dim": 7, "state_dim": 7, "noise": "keyed" if params.get("noise") == "keyed" else "server"}


def _connect(address: str, timeout: float):
    from websockets.sync.client import connect

    if not address.startswith(("ws://", "wss://")):
        raise ValueError(f"--policy vla-eval needs --address ws://HOST:PORT, got {address!r}")
    try:
        ws = connect(address, compression=None, max_size=MAX_REPLY_BYTES, open_timeout=timeout, close_timeout=1)
        ws.send(pack("hello", {"harness_version": "sfbench", "protocol_version": PROTOCOL_VERSION}, 0))
        kind, payload = unpack(ws.recv(timeout=timeout))
    except (OSError, TimeoutError) as exc:
        raise RuntimeError(f"no vla-eval model server at {address}: {exc}") from None
    if kind != "hello":
        ws.close()
        raise RuntimeError(f"the vla-eval server at {address} answered HELLO with {kind!r}")
    meta = identity(payload)
    validate_metadata(meta)
    return ws, meta


@POLICIES.register("vla-eval")
class VlaEvalPolicy(WebsocketPolicy):
    name = "vla-eval"
    wire: ClassVar[str] = "vla-eval"
    """The protocol it speaks: vla-eval's model-server websocket protocol."""
    connect = staticmethod(_connect)

    def __init__(self, address: str, timeout: float = 60.0, instruction: str = ""):
        super().__init__(address, timeout, instruction)
        self.seq, self.in_episode = 0, False

    def _send(self, kind: str, payload: dict) -> int:
        self.seq += 1
        self.ws.send(pack(kind, payload, self.seq))
        return self.seq

    def reset(self) -> None:
        """End the previous episode, if any; the next ``act`` starts a new one (the server resets its
        model), sending the episode's noise stream when the server draws from it."""
        if self.in_episode:
            self._send("episode_end", {})
        self.in_episode = False

    def act(self, window, rng):
        if not self.in_episode:
            task = {"description": self.instruction or window.get("instruction", "")}
            if self.meta.get("noise") == "keyed":
                task[RNG_FIELD] = rng_state(rng)
            self._send("episode_start", {"task": task})
            self.in_episode = True
        obs = {"images": {CAMERA: np.ascontiguousarray(window["images"][-1])},
               "state": np.asarray(window["states"][-1], dtype=np.float32),
               "task_description": self.instruction or window.get("instruction", "")}
        self._send("observation", obs)
        while True:
            kind, payload = unpack(self.ws.recv(timeout=self.timeout))
            if kind == "error":
                raise RuntimeError(f"vla-eval server {self.address}: {payload.get('error')}")
            if kind == "action":
                break  # (a HELLO or anything else in between is not an answer)
        actions = np.asarray(payload.get("actions"), dtype=np.float32)
        if actions.ndim == 2 and len(actions):
            actions = actions[:1]
        if actions.shape not in ((7,), (1, 7)) or not np.all(np.isfinite(actions)):
            raise RuntimeError(f"the vla-eval server's actions must be (7,) or (k, 7) finite floats, got "
                               f"{actions.dtype} {actions.shape}")
        return self.mapped(actions.reshape(1, 7), window)

    def close(self) -> None:
        try:
            if self.in_episode:
                self._send("episode_end", {})
            self.ws.close()
        except Exception:  # noqa: BLE001  (closing a connection that is already gone)
            pass
