"""``--policy remote --address HOST:PORT``: a policy served by another process (``sfbench serve``,
or ``robustbench_sf.run.remote.PolicyServer`` in a few lines of any Python environment; the protocol
is in ``robustbench_sf.run.remote``). Records are keyed by the name and checkpoint id the server
declares; a dead or hung server fails the episodes it should have answered, as recorded faults."""
from __future__ import annotations

import json
import uuid
from typing import ClassVar

import numpy as np

from robustbench_sf.api import Policy
from robustbench_sf.registry import POLICIES
from robustbench_sf.run.remote import PolicyClient, rng_state


@POLICIES.register("remote")
class RemotePolicy(Policy):
    name = "remote"
    remote: ClassVar[bool] = True
    """The runner asks the server who it is (``handshake``) instead of reading a checkpoint file."""
    wire: ClassVar[str] = "sfbench"
    """The protocol it speaks: ``sfbench serve --wire sfbench``."""

    def __init__(self, address: str, timeout: float = 60.0):
        self.client = PolicyClient(address, timeout)
        self.meta = self.client.hello()
        for key in ("n_obs_steps", "history_steps", "horizon", "n_action_steps"):
            setattr(self, key, self.meta[key])
        self.train_meta = {"image_size": self.meta["image_size"]}
        self.episode = uuid.uuid4().hex
        """This episode's id on the server (its own policy state there; a new one at every reset)."""

    @classmethod
    def from_checkpoint(cls, address: str) -> "RemotePolicy":
        return cls(address)

    @classmethod
    def handshake(cls, address: str) -> dict:
        """The server's validated metadata (one connection, closed again)."""
        client = PolicyClient(address, timeout=10.0)
        try:
            return client.hello()
        finally:
            client.close()

    def reset(self) -> None:
        self.episode = uuid.uuid4().hex
        self.client.call({"cmd": "reset", "episode": self.episode})

    def act(self, window, rng):
        sent = {k: window[k] for k in ("images", "states", "history", "instruction") if k in window}
        reply = self.client.call({"cmd": "act", "window": sent,
                                  "rng": rng_state(rng), "episode": self.episode})
        rng.bit_generator.state = json.loads(reply["rng"])
        return reply["chunk"]

    def pad_action(self, state: np.ndarray) -> np.ndarray:
        """The server's own history padding (trained policies pad with their training mid-range)."""
        reply = self.client.call({"cmd": "pad", "state": np.asarray(state, dtype=np.float32), "episode": self.episode})
        return np.asarray(reply["action"], dtype=np.float32)
