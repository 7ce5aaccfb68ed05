"""What the websocket policy clients share (``--policy openpi``, ``--policy vla-eval``): connect
and read the server's identity, take the window sizes it declares, and answer the runner's
``handshake`` and ``from_checkpoint`` (the "checkpoint" of a served policy is its address), and
map the server's actions to sfbench's.

The action mapping is chosen in the address's query: ``ws://HOST:PORT`` (or ``?actions=absolute``)
takes the server's actions as sfbench's own, the absolute end-effector pose (position m in the
world frame, rotation vector rad relative to the gripper-down frame ``EEF_NOMINAL_FRAME``) and the
gripper command (-1 open .. 1 closed); ``?actions=delta`` takes them as LIBERO-style deltas from
the observed pose: position change (m, world frame) and rotation change (axis-angle rad, world
frame, applied on the left), a chunk's rows accumulating in order, the gripper command as given.
The ``actions`` key is sfbench's and is not sent to the server. Records of a delta mapping are kept
apart and say so: their checkpoint id ends in ``:delta``.

The noise: an sfbench server (``sfbench serve --wire openpi`` / ``--wire vla-eval``) declares that it
draws from the episode's keyed stream, which the client sends with the episode, so its records equal
an in-process run's; any other server draws noise of its own, and its records say so: their
checkpoint id ends in ``:server-noise`` (its records are not common-random-number paired across
conditions, and never pool with keyed ones).
"""
from __future__ import annotations

from typing import ClassVar
from urllib.parse import parse_qsl, urlencode, urlsplit, urlunsplit

import numpy as np

from robustbench_sf.api import EEF_NOMINAL_FRAME, Policy

ACTION_MAPPINGS = ("absolute", "delta")
"""How a server's actions are read (see the module docstring)."""


def split_address(address: str) -> tuple[str, str]:
    """(the server's URL without sfbench's ``actions`` key, the action mapping); ValueError for an
    unknown mapping."""
    parts = urlsplit(address)
    query = parse_qsl(parts.query, keep_blank_values=True)
    mapping = dict(query).get("actions", "absolute")
    if mapping not in ACTION_MAPPINGS:
        raise ValueError(f"actions={mapping!r} in {address!r}: valid mappings are {', '.join(ACTION_MAPPINGS)}")
    rest = urlencode([(k, v) for k, v in query if k != "actions"])
    return urlunsplit(parts._replace(query=rest)), mapping


def delta_to_absolute(chunk: np.ndarray, state: np.ndarray) -> np.ndarray:
    """(k, 7) delta actions from ``state`` (7,) -> (k, 7) absolute actions (module docstring)."""
    from scipy.spatial.transform import Rotation

    chunk = np.asarray(chunk, dtype=np.float64).reshape(-1, 7)
    pos = np.asarray(state[:3], dtype=np.float64)
    world = EEF_NOMINAL_FRAME @ Rotation.from_rotvec(np.asarray(state[3:6], dtype=np.float64)).as_matrix()
    out = np.empty_like(chunk)
    for i, row in enumerate(chunk):
        pos = pos + row[:3]
        world = Rotation.from_rotvec(row[3:6]).as_matrix() @ world
        out[i, :3], out[i, 3:6], out[i, 6] = pos, Rotation.from_matrix(EEF_NOMINAL_FRAME.T @ world).as_rotvec(), row[6]
    return out.astype(np.float32)


class WebsocketPolicy(Policy):
    remote: ClassVar[bool] = True
    """The runner asks the server who it is (``handshake``) instead of reading a checkpoint file."""
    wire: ClassVar[str] = ""
    """The protocol it speaks (set by each client)."""

    @staticmethod
    def connect(address: str, timeout: float):
        """(an open websocket, the validated identity metadata) of the server at ``address``."""
        raise NotImplementedError

    @staticmethod
    def named(meta: dict, mapping: str) -> dict:
        """The server's identity ``meta`` with its checkpoint id naming a non-absolute action mapping
        (``:delta``) and noise that is not the episode's keyed stream (``:server-noise``)."""
        suffix = ("" if mapping == "absolute" else f":{mapping}") + ("" if meta.get("noise") == "keyed"
                                                                      else ":server-noise")
        return {**meta, "checkpoint": meta["checkpoint"] + suffix} if suffix else meta

    @classmethod
    def _open(cls, address: str, timeout: float):
        """``connect`` to the address's server: (websocket, identity, URL sent to it, action mapping)."""
        url, mapping = split_address(address)
        ws, meta = cls.connect(url, timeout)
        return ws, cls.named(meta, mapping), url, mapping

    def __init__(self, address: str, timeout: float = 60.0, instruction: str = ""):
        self.timeout, self.instruction = timeout, instruction
        self.ws, self.meta, self.address, self.actions = self._open(address, timeout)
        for key in ("n_obs_steps", "history_steps", "horizon", "n_action_steps"):
            setattr(self, key, self.meta[key])
        self.train_meta = {"image_size": self.meta.get("image_size")}

    @classmethod
    def from_checkpoint(cls, address: str):
        return cls(address)

    @classmethod
    def handshake(cls, address: str) -> dict:
        ws, meta, _, _ = cls._open(address, 10.0)
        ws.close()
        return meta

    def mapped(self, chunk, window) -> np.ndarray:
        """The server's reply ``chunk`` as sfbench's absolute actions (the address's mapping)."""
        if self.actions == "delta":
            return delta_to_absolute(chunk, np.asarray(window["states"][-1]))
        return chunk
