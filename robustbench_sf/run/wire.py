"""The policy server's wire and its checks, apart from the server and client that use them
(``robustbench_sf.run.remote``, whose docstring describes the protocol): message framing (a 4-byte
big-endian length, then msgpack with numpy arrays as ``__ndarray__`` maps), the episode's random
stream as a JSON string, the metadata a server declares, and the checks every request passes
against it (``check_window``: shapes and dtypes before anything is decoded further; ``message_cap``:
the largest message a declared window can need)."""
from __future__ import annotations

import json
import socket
import struct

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


_DTYPES = {"|u1", "<f4", "<f8", "<i4", "<i8", "|b1"}
"""The array dtypes the protocol carries (uint8 images, float states and actions, ints, bools)."""


def _decode(obj):
    if obj.get("__ndarray__"):
        data, dtype, shape = obj.get("data"), obj.get("dtype"), obj.get("shape")
        if not isinstance(data, bytes) or dtype not in _DTYPES or not isinstance(shape, list) or \
                not all(isinstance(d, int) and d >= 0 for d in shape):
            raise ValueError("malformed array (an ndarray marker needs data bytes, a dtype of "
                             f"{sorted(_DTYPES)} and a shape)")
        if int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize != len(data):
            raise ValueError(f"array of shape {shape} and dtype {dtype} does not match its {len(data)} data bytes")
        return np.frombuffer(data, dtype=np.dtype(dtype)).reshape(shape).copy()  # writable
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


class ForeignProtocol(ValueError):
    """The peer speaks HTTP (a websocket upgrade, say), not this 4-byte-length protocol."""


class TooLarge(ValueError):
    """A message longer than the receiver's cap."""


_HTTP_STARTS = (b"GET ", b"POST", b"HEAD", b"PUT ", b"HTTP", b"OPTI", b"DELE", b"PATC", b"CONN")


def recv(sock: socket.socket, max_bytes: int | None = None) -> dict:
    """One message: a 4-byte big-endian length, then msgpack. ``max_bytes``: refuse a longer one
    before reading it (``TooLarge``); an HTTP request line is ``ForeignProtocol``, never a length."""
    head = _recv_exact(sock, _HEADER.size)
    if head in _HTTP_STARTS:
        raise ForeignProtocol(head.decode("latin-1"))
    (n,) = _HEADER.unpack(head)
    if max_bytes is not None and n > max_bytes:
        raise TooLarge(f"a message of {n:,} bytes is over this server's cap of {max_bytes:,} bytes (from the "
                       "policy's declared window)")
    try:
        msg = msgpack.unpackb(_recv_exact(sock, n), object_hook=_decode, raw=False)
    except (msgpack.ExtraData, msgpack.FormatError, msgpack.StackError, TypeError, KeyError) as exc:
        raise ValueError(f"not an sfbench message: {exc}") from None
    if not isinstance(msg, dict):
        raise ValueError("not an sfbench message: a message is a map")
    return msg


HTTP_REFUSAL = (b"HTTP/1.1 400 Bad Request\r\nContent-Type: text/plain\r\nConnection: close\r\n\r\n"
                b"sfbench serve speaks its own protocol (a 4-byte length, then msgpack), not HTTP or websocket; "
                b"use sfbench's client (sfbench run --policy remote --address HOST:PORT)\n")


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
    from robustbench_sf.protocol.conditions import NAME_PATTERN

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


MAX_BATCH = 256
"""The most ``act`` requests one batched call answers."""


def check_max_batch(max_batch) -> int:
    """``max_batch`` as an int in [1, MAX_BATCH], or a one-line SfbenchError naming ``--max-batch``."""
    if not 1 <= int(max_batch) <= MAX_BATCH:
        raise SfbenchError(f"--max-batch must be in [1, {MAX_BATCH}], got {max_batch}")
    return int(max_batch)


def message_cap(meta: dict) -> int:
    """The longest request a server of ``meta`` reads (bytes): a window of its declared frame count
    and image size (1024 px when it declares none) with room for states, history and framing."""
    side = meta.get("image_size") or 1024
    frames = max(int(meta.get("n_obs_steps") or 1), 1)
    return frames * side * side * 3 + 64 * 1024 * (frames + int(meta.get("history_steps") or 1)) + 64 * 1024


RNG_FIELD = "sfbench_rng"
"""The field in which sfbench's ``--policy vla-eval`` client sends the episode's noise stream (a
numpy PCG64 state, JSON, as ``rng_state``) in vla-eval's EPISODE_START task, to a server that
declares ``noise: keyed`` (``sfbench serve --wire vla-eval``)."""

MAX_INSTRUCTION_CHARS = 4096
"""The longest instruction text a window may carry (a task's sentence is a few dozen characters)."""


def check_window(window, meta: dict) -> dict:
    """``window`` as the served policy declared it, or ValueError (one line) saying what differs.
    Its ``instruction`` (the task in words) is optional on the wire: an older client sends none and
    the served policy sees ``""``."""
    if not isinstance(window, dict):
        raise ValueError("window must be a map of images, states and history")
    t, side = int(meta["n_obs_steps"]), meta.get("image_size")
    images, states, history = window.get("images"), window.get("states"), window.get("history")
    if not isinstance(images, np.ndarray) or images.dtype != np.uint8 or images.ndim != 4 or images.shape[0] != t \
            or images.shape[3] != 3 or images.shape[1] != images.shape[2] \
            or (side is not None and images.shape[1] != side):
        want = f"({t}, {side or 'S'}, {side or 'S'}, 3)"
        got = f"{images.dtype} {images.shape}" if isinstance(images, np.ndarray) else type(images).__name__
        raise ValueError(f"window images must be uint8 {want}, got {got}")
    for name, arr, rows in (("states", states, t), ("history", history, int(meta["history_steps"]))):
        if not isinstance(arr, np.ndarray) or arr.dtype.kind != "f" or arr.shape != (rows, STATE_DIM if
                                                                                      name == "states" else ACTION_DIM):
            got = f"{arr.dtype} {arr.shape}" if isinstance(arr, np.ndarray) else type(arr).__name__
            raise ValueError(f"window {name} must be float ({rows}, 7), got {got}")
    instruction = window.get("instruction", "")
    if not isinstance(instruction, str) or len(instruction) > MAX_INSTRUCTION_CHARS:
        raise ValueError(f"window instruction must be a string of at most {MAX_INSTRUCTION_CHARS} characters")
    return {"images": images, "states": states.astype(np.float32, copy=False),
            "history": history.astype(np.float32, copy=False), "instruction": instruction}
