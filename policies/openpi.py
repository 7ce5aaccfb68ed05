"""``--policy openpi --address ws://HOST:PORT``: a policy behind an openpi websocket policy server
(openpi's own ``serve_policy.py``, or ``sfbench serve --wire openpi``). The wire and the observation
mapping are in ``robustbench_sf.run.openpi_wire``. Records are keyed by what the server declares
(sfbench's block of its metadata, or ``remote-openpi`` with a checkpoint id ``openpi-<hash of its
metadata>:server-noise`` for a foreign server). A foreign server's noise is its own, not the
episode's keyed stream, and its checkpoint id says so (``:server-noise``); an sfbench server draws
the episode's stream, which this client sends with every request."""
from __future__ import annotations

import json
from typing import ClassVar

import numpy as np

from robustbench_sf.policies.websocket_policy import WebsocketPolicy
from robustbench_sf.registry import POLICIES
from robustbench_sf.run.openpi_wire import OBSERVATION, PAD, RNG, WINDOW, identity, packb, unpackb
from robustbench_sf.run.remote import rng_state, validate_metadata


def _connect(address: str, timeout: float):
    from websockets.sync.client import connect

    if not address.startswith(("ws://", "wss://")):
        raise ValueError(f"--policy openpi needs --address ws://HOST:PORT, got {address!r}")
    try:
        ws = connect(address, compression=None, max_size=None, open_timeout=timeout, close_timeout=1)
        metadata = unpackb(ws.recv(timeout=timeout))
    except (OSError, TimeoutError) as exc:
        raise RuntimeError(f"no openpi policy server at {address}: {exc}") from None
    meta = identity(metadata)
    validate_metadata(meta)
    return ws, meta


@POLICIES.register("openpi")
class OpenpiPolicy(WebsocketPolicy):
    name = "openpi"
    wire: ClassVar[str] = "openpi"
    """The protocol it speaks: ``sfbench serve --wire openpi``, or openpi's own server."""
    connect = staticmethod(_connect)

    def __init__(self, address: str, timeout: float = 60.0, instruction: str = ""):
        super().__init__(address, timeout, instruction)
        self.keyed = self.meta.get("noise") == "keyed"
        """An sfbench server draws from the episode's stream; a foreign one from its own."""

    def reset(self) -> None:  # one connection per episode: the server's per-episode buffers start over
        self.ws.close()
        ws, meta = _connect(self.address, self.timeout)
        self.ws, self.meta = ws, self.named(meta, self.actions)

    def pad_action(self, state):
        """An sfbench server's own history padding (a trained policy pads with its training
        actions' mid-range); a foreign server's clients pad with the held pose (its own window
        is kept on its side)."""
        if not self.keyed:
            return super().pad_action(state)
        self.ws.send(packb({PAD: np.asarray(state, dtype=np.float32)}))
        reply = unpackb(self.ws.recv(timeout=self.timeout))
        if not isinstance(reply, dict) or PAD not in reply:
            raise RuntimeError(f"openpi server {self.address}: {reply if isinstance(reply, str) else 'no padding'}")
        return np.asarray(reply[PAD], dtype=np.float32)

    def act(self, window, rng):
        obs = {OBSERVATION["image"]: window["images"][-1], OBSERVATION["state"]: window["states"][-1],
               OBSERVATION["prompt"]: self.instruction or window.get("instruction", "")}
        if self.keyed:
            obs[WINDOW] = {k: window[k] for k in ("images", "states", "history", "instruction") if k in window}
            obs[RNG] = rng_state(rng)
        self.ws.send(packb(obs))
        reply = unpackb(self.ws.recv(timeout=self.timeout))
        if self.keyed and isinstance(reply.get(RNG), str):
            rng.bit_generator.state = json.loads(reply[RNG])
        chunk = np.asarray(reply.get(OBSERVATION["actions"]), dtype=np.float32)
        return self.mapped(chunk, window)
