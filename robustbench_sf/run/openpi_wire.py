"""openpi's websocket policy protocol, both ways: ``sfbench serve --wire openpi`` serves any sfbench
policy to openpi clients (``openpi_client.WebsocketClientPolicy``), and ``--policy openpi --address
ws://HOST:PORT`` evaluates a policy behind an openpi policy server.

The wire (openpi's ``websocket_policy_server`` / ``msgpack_numpy``): a websocket; the server speaks
first with its metadata; then each client message is an observation and each reply an action dict,
both msgpack maps whose arrays are ``{b"__ndarray__": True, b"data", b"dtype", b"shape"}``; a text
reply is an error. The observation mapping, declared once (``OBSERVATION``):

    observation/image   uint8 (H, W, 3)     the newest camera frame (the task's camera, H = W = the
                                            policy's image size, px)
    observation/state   float32 (7,)        eef position (m), rotation vector (rad), gripper (m)
    prompt              str                 the task's instruction
    -> actions          float32 (T_p, 7)    absolute eef pose + gripper, the first n_action_steps run

An openpi client sends one frame at a time, so the sfbench server keeps, per connection (one
connection = one episode), the last n_obs_steps frames and states and the actions it returned, and
draws its noise from its own stream (not the episode's: such records are not keyed). sfbench's own client also sends
``sfbench/window`` (the whole window: frames, states, executed history) and ``sfbench/rng`` (the
episode's noise stream), and asks for the policy's own history padding at an episode's start
(``{"sfbench/pad": state (7,)}`` -> ``{"sfbench/pad": action (7,)}``: a trained policy pads with its
training actions' mid-range), so a policy served this way gives the in-process records exactly.
"""
from __future__ import annotations

import hashlib
import json

import numpy as np

from robustbench_sf.api import ACTION_DIM, STATE_DIM

OBSERVATION = {"image": "observation/image", "state": "observation/state", "prompt": "prompt", "actions": "actions"}
"""openpi observation and action keys sfbench reads and writes (LIBERO-style names)."""
WINDOW, RNG, PAD = "sfbench/window", "sfbench/rng", "sfbench/pad"
"""Extra keys sfbench's own client sends: the whole window, the episode's noise stream, and a
request for the policy's history padding."""
_DTYPES = {"|u1", "<f4", "<f8", "<i4", "<i8", "|b1"}


def _pack_array(obj):
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind in ("V", "O", "c"):
            raise ValueError(f"unsupported dtype {obj.dtype}")
        arr = np.ascontiguousarray(obj)
        return {b"__ndarray__": True, b"data": arr.tobytes(), b"dtype": arr.dtype.str, b"shape": list(arr.shape)}
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"cannot send {type(obj).__name__}")


def _unpack_array(obj):
    if b"__ndarray__" in obj or "__ndarray__" in obj:
        data, dtype, shape = (obj.get(k.encode(), obj.get(k)) for k in ("data", "dtype", "shape"))
        if isinstance(dtype, bytes):
            dtype = dtype.decode()
        if not isinstance(data, bytes) or dtype not in _DTYPES or not isinstance(shape, (list, tuple)) or \
                not all(isinstance(d, int) and d >= 0 for d in shape) or \
                int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize != len(data):
            raise ValueError("malformed array in an openpi message")
        return np.frombuffer(data, dtype=np.dtype(dtype)).reshape(shape).copy()
    if b"__npgeneric__" in obj:
        return obj[b"data"]
    return {k.decode() if isinstance(k, bytes) else k: v for k, v in obj.items()}


def packb(obj) -> bytes:
    import msgpack

    return msgpack.packb(obj, default=_pack_array, use_bin_type=True)


def unpackb(data: bytes):
    """An openpi message (bytes or str keys both read as str)."""
    import msgpack

    if isinstance(data, str):
        raise RuntimeError(f"the openpi server reported an error: {data.strip()[:500]}")
    try:
        return msgpack.unpackb(data, object_hook=_unpack_array, raw=False, strict_map_key=False)
    except (msgpack.ExtraData, msgpack.FormatError, msgpack.StackError, TypeError, KeyError) as exc:
        raise ValueError(f"not an openpi message: {exc}") from None


def identity(metadata: dict) -> dict:
    """What the runner keys records by, from an openpi server's metadata: sfbench's own block when
    an sfbench server sent it, else an ``openpi`` name and a checkpoint id hashed from the metadata
    (the same server, the same rows), a one-frame window and an 8-step chunk unless it declares
    ``action_horizon``."""
    own = metadata.get("sfbench") if isinstance(metadata, dict) else None
    if isinstance(own, dict):
        return dict(own)
    text = json.dumps(metadata, sort_keys=True, default=str)
    horizon = metadata.get("action_horizon") if isinstance(metadata, dict) else None
    horizon = horizon if isinstance(horizon, int) and 1 <= horizon <= 1000 else 8
    return {"name": "openpi", "checkpoint": "openpi-" + hashlib.sha256(text.encode()).hexdigest()[:16],
            "n_obs_steps": 1, "history_steps": 1, "horizon": horizon, "n_action_steps": horizon,
            "image_size": None, "action_dim": ACTION_DIM, "state_dim": STATE_DIM, "noise": "server"}


class OpenpiServer:
    """Serves an sfbench ``policy`` over openpi's protocol on ``host:port`` (0: any free port); one
    thread per connection, one episode per connection. A stateless policy (``Kind.batches``) is shared
    and concurrent connections' requests are answered together (``max_batch``, ``max_wait_s`` s, as
    on sfbench's wire); a stateful one is copied per connection."""

    def __init__(self, policy, host: str = "127.0.0.1", port: int = 0, checkpoint: str = "none",
                 instruction: str = "", max_batch: int = 16, max_wait_s: float = 0.002):
        import threading

        from websockets.sync.server import serve

        from robustbench_sf.api import kind_of
        from robustbench_sf.run.act_batcher import ActBatcher
        from robustbench_sf.run.remote import message_cap, metadata_of
        from robustbench_sf.run.wire import check_max_batch

        self.policy, self.meta = policy, metadata_of(policy, checkpoint)
        self.instruction = instruction
        self.lock = threading.Lock()
        self.shared = kind_of(policy).batches  # stateless: one object serves every connection
        self.batcher = ActBatcher(policy, check_max_batch(max_batch), max_wait_s, self.lock) \
            if self.shared and max_batch > 1 else None
        self.cap = message_cap(self.meta)
        self.server = serve(self._handle, host, port, compression=None, max_size=self.cap)
        self.address = "ws://%s:%d" % self.server.socket.getsockname()[:2]

    def serve_forever(self) -> None:
        self.server.serve_forever()

    def start(self) -> "OpenpiServer":
        import threading

        threading.Thread(target=self.serve_forever, daemon=True).start()
        return self

    def shutdown(self) -> None:
        self.server.shutdown()

    def _handle(self, ws) -> None:
        import copy

        from websockets.exceptions import ConnectionClosed

        from robustbench_sf.run.remote import check_window, rng_from_state, rng_state

        ws.send(packb({"sfbench": {**self.meta, "noise": "keyed"}, "observation": OBSERVATION,
                       "action_horizon": self.meta["horizon"]}))
        policy = self.policy if self.shared else copy.deepcopy(self.policy)
        frames, states, history, rng = [], [], [], np.random.default_rng(0)
        try:
            for message in ws:
                try:
                    obs = unpackb(message)
                    if not isinstance(obs, dict):
                        raise ValueError("an observation is a map")
                    if PAD in obs:  # sfbench's client: the policy's own history padding for this state
                        state = np.asarray(obs[PAD], dtype=np.float32).reshape(-1)
                        if state.shape != (STATE_DIM,):
                            raise ValueError(f"{PAD} needs a state ({STATE_DIM},), got {state.shape}")
                        ws.send(packb({PAD: np.asarray(policy.pad_action(state), dtype=np.float32)}))
                        continue
                    if WINDOW in obs:  # sfbench's own client: the whole window and the episode's noise
                        window = check_window(obs[WINDOW], self.meta)
                        rng = rng_from_state(obs[RNG]) if isinstance(obs.get(RNG), str) else rng
                    else:
                        window = self._window(policy, obs, frames, states, history)
                    prompt = obs.get(OBSERVATION["prompt"])  # the client's instruction, else the server's
                    window["instruction"] = prompt if isinstance(prompt, str) and prompt else self.instruction
                    if self.batcher is not None:  # concurrent connections share a forward pass
                        chunk = np.asarray(self.batcher.act(window, rng), dtype=np.float32)
                    else:
                        with self.lock:
                            chunk = np.asarray(policy.act(window, rng), dtype=np.float32)
                    history.extend(chunk[: self.meta["n_action_steps"]])
                    reply = {OBSERVATION["actions"]: chunk}
                    if WINDOW in obs:
                        reply[RNG] = rng_state(rng)
                    ws.send(packb(reply))
                except Exception as exc:  # noqa: BLE001  (openpi's convention: an error is a text message)
                    ws.send(f"{type(exc).__name__}: {exc}")
        except ConnectionClosed:
            return

    def _window(self, policy, obs: dict, frames: list, states: list, history: list) -> dict:
        """An sfbench window from one openpi observation, with the connection's frame, state and
        action buffers (the first frame repeated, the history padded with the policy's hold action)."""
        from robustbench_sf.run.remote import check_window

        image, state = obs.get(OBSERVATION["image"]), obs.get(OBSERVATION["state"])
        if not isinstance(image, np.ndarray) or not isinstance(state, np.ndarray) or state.shape != (STATE_DIM,):
            raise ValueError(f"an observation needs {OBSERVATION['image']} (H, W, 3) uint8 and "
                             f"{OBSERVATION['state']} ({STATE_DIM},)")
        t, h = self.meta["n_obs_steps"], self.meta["history_steps"]
        frames.append(image)
        states.append(state.astype(np.float32))
        del frames[:-t], states[:-t]
        if not history:
            history.extend([policy.pad_action(states[0])] * h)
        del history[:-h]
        window = {"images": np.stack([frames[0]] * (t - len(frames)) + frames),
                  "states": np.stack([states[0]] * (t - len(states)) + states),
                  "history": np.stack(history).astype(np.float32)}
        return check_window(window, self.meta)
