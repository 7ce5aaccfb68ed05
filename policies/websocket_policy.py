"""What the websocket policy clients share (``--policy openpi``, ``--policy vla-eval``): connect
and read the server's identity, take the window sizes it declares, and answer the runner's
``handshake`` and ``from_checkpoint`` (the "checkpoint" of a served policy is its address)."""
from __future__ import annotations

from typing import ClassVar

from robustbench_sf.api import Policy


class WebsocketPolicy(Policy):
    remote: ClassVar[bool] = True
    """The runner asks the server who it is (``handshake``) instead of reading a checkpoint file."""
    wire: ClassVar[str] = ""
    """The protocol it speaks (set by each client)."""

    @staticmethod
    def connect(address: str, timeout: float):
        """(an open websocket, the validated identity metadata) of the server at ``address``."""
        raise NotImplementedError

    def __init__(self, address: str, timeout: float = 60.0, instruction: str = ""):
        self.address, self.timeout, self.instruction = address, timeout, instruction
        self.ws, self.meta = self.connect(address, timeout)
        for key in ("n_obs_steps", "history_steps", "horizon", "n_action_steps"):
            setattr(self, key, self.meta[key])
        self.train_meta = {"image_size": self.meta.get("image_size")}

    @classmethod
    def from_checkpoint(cls, address: str):
        return cls(address)

    @classmethod
    def handshake(cls, address: str) -> dict:
        ws, meta = cls.connect(address, 10.0)
        ws.close()
        return meta
