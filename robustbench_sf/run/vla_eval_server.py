"""Any sfbench policy behind vla-eval's model-server protocol (``sfbench serve --wire vla-eval``):
vla-eval's orchestrator, on its own benchmarks or on sfbench's (``vla_eval_benchmark``), evaluates it
as it evaluates any vla-eval model server.

The server is vla-eval's own (their ``PredictModelServer`` and ``serve``); this class answers each
observation as sfbench's runner would step the policy in-process: it keeps each session's last
``n_obs_steps`` frames and states and the ``history_steps`` actions it returned (padded with the
policy's ``pad_action`` at the episode's first observation), asks the policy for a chunk when the
last one's first ``n_action_steps`` actions are spent, and returns one action (7,) per observation
(vla-eval executes one per control step). The observation mapping is ``--policy vla-eval``'s:
``images[CAMERA]`` (H, W, 3) uint8 at the policy's image size, ``state`` (7,), ``task_description``
(the window's instruction).

The noise: when the episode's task (vla-eval's EPISODE_START) names sfbench's key, as
``vla_eval_benchmark`` does (``task``, ``condition``, ``seed``, ``episode_idx``), the policy draws from
that episode's keyed stream, so the records equal an in-process run's action for action; otherwise
from a stream of its own (the HELLO's ``noise`` says which: "keyed" needs the key). The HELLO's
``observation_params`` tell an sfbench benchmark the image size, the policy's name and its
checkpoint id, which key its records.
"""
from __future__ import annotations

import copy
from collections import deque

import numpy as np
from vla_eval.model_servers.predict import PredictModelServer

from robustbench_sf.api import kind_of
from robustbench_sf.rollout.seeding import EpisodeStreams

CAMERA = "front"
"""The camera name observations carry (the built-in tasks' camera; any single image is taken)."""
KEY_FIELDS = ("task", "condition", "seed", "episode_idx")
"""The EPISODE_START task fields that name an sfbench episode key."""


def action_spec() -> dict:
    """sfbench's action in vla-eval's terms: absolute position (m), axis-angle rotation (rad), gripper
    command (-1 open .. 1 closed); what the server sends and the benchmark consumes."""
    from vla_eval.specs import GRIPPER_CLOSE_POS, POSITION_ABSOLUTE, ROTATION_AA

    return {"position": POSITION_ABSOLUTE, "rotation": ROTATION_AA, "gripper": GRIPPER_CLOSE_POS}


def observation_spec(camera: str) -> dict:
    """sfbench's observation in vla-eval's terms: one RGB camera, the instruction, the (7,) state."""
    from vla_eval.specs import IMAGE_RGB, LANGUAGE, DimSpec

    return {camera: IMAGE_RGB, "language": LANGUAGE, "state": DimSpec("state", 7, "eef_pos3_axisangle3_gripper1")}


class _Session:
    """One episode's window and chunk on the server."""

    def __init__(self, policy, rng, image: np.ndarray, state: np.ndarray):
        self.policy, self.rng = policy, rng
        policy.reset()
        n = policy.n_obs_steps
        self.images, self.states = deque([image] * n, maxlen=n), deque([state] * n, maxlen=n)
        pad = np.asarray(policy.pad_action(state), dtype=np.float32)
        self.history = deque([pad] * policy.history_steps, maxlen=policy.history_steps)
        self.chunk, self.k = None, 0


class SfbenchModelServer(PredictModelServer):
    """See the module docstring. ``checkpoint``: the id records are keyed by (the file's hash)."""

    def __init__(self, policy, checkpoint: str = "none"):
        super().__init__()
        self.policy, self.checkpoint = policy, checkpoint
        self.size = (getattr(policy, "train_meta", {}) or {}).get("image_size")
        self.sessions: dict[str, _Session] = {}
        self.tasks: dict[str, dict] = {}

    def get_observation_params(self) -> dict:
        params = {"policy": self.policy.name, "checkpoint": self.checkpoint}
        return {**params, "image_size": int(self.size)} if self.size else params

    def get_action_spec(self) -> dict:
        return action_spec()

    def get_observation_spec(self) -> dict:
        return observation_spec(CAMERA)

    async def on_episode_start(self, config: dict, ctx) -> None:
        await super().on_episode_start(config, ctx)
        self.tasks[ctx.session_id] = dict(config.get("task") or {})
        self.sessions.pop(ctx.session_id, None)

    async def on_episode_end(self, result: dict, ctx) -> None:
        await super().on_episode_end(result, ctx)
        self.sessions.pop(ctx.session_id, None)

    def _rng(self, task: dict, episode_id: str) -> np.random.Generator:
        """The episode's keyed stream when the task names its key, else one of the server's own."""
        if all(k in task for k in KEY_FIELDS):
            return EpisodeStreams(int(task["seed"]), str(task["task"]), str(task["condition"]),
                                  int(task["episode_idx"])).policy()
        return np.random.default_rng(abs(hash(episode_id)))

    def predict(self, obs: dict, ctx) -> dict:
        images = obs.get("images") or {}
        image = images.get(CAMERA, next(iter(images.values()), None)) if isinstance(images, dict) else None
        image = np.asarray(image) if image is not None else None
        if image is None or image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3 \
                or (self.size and image.shape[:2] != (self.size, self.size)):
            got = f"{image.dtype} {image.shape}" if image is not None else "none"
            raise ValueError(f"the observation's image must be uint8 ({self.size or 'S'}, {self.size or 'S'}, 3), "
                             f"got {got}")
        state = np.asarray(obs.get("state"), dtype=np.float32).reshape(-1)
        if state.shape != (7,):
            raise ValueError(f"the observation's state must be (7,) floats, got {state.shape}")
        session = self.sessions.get(ctx.session_id)
        if session is None:
            policy = self.policy if kind_of(self.policy).batches else copy.deepcopy(self.policy)
            session = self.sessions[ctx.session_id] = _Session(
                policy, self._rng(self.tasks.get(ctx.session_id, {}), ctx.episode_id), image, state)
        else:
            session.images.append(image)
            session.states.append(state)
        policy = session.policy
        if session.chunk is None or session.k >= min(policy.n_action_steps, len(session.chunk)):
            window = {"images": np.stack(session.images), "states": np.stack(session.states),
                      "history": np.stack(session.history), "instruction": str(obs.get("task_description") or "")}
            session.chunk, session.k = np.asarray(policy.act(window, session.rng), dtype=np.float32), 0
        action = session.chunk[session.k]
        session.k += 1
        session.history.append(action)
        return {"actions": action}


def serve_vla_eval(policy, host: str, port: int, checkpoint: str, on_ready=None) -> None:
    """Serve ``policy`` with vla-eval's server until interrupted; ``on_ready(address)`` once listening."""
    import anyio
    from vla_eval.model_servers.serve import serve_async

    async def main() -> None:
        async with anyio.create_task_group() as tg:
            bound = await tg.start(serve_async, SfbenchModelServer(policy, checkpoint), host, port)
            if on_ready is not None:
                on_ready(f"ws://{host}:{bound}")

    anyio.run(main)
