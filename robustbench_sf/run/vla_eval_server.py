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

The noise: when the episode's task (vla-eval's EPISODE_START) carries the episode's noise stream
(``RNG_FIELD``, as sfbench's ``--policy vla-eval`` client sends it) or names sfbench's key, as
``vla_eval_benchmark`` does (``task``, ``condition``, ``seed``, ``episode_idx``), the policy draws from
that episode's keyed stream, so the records equal an in-process run's action for action; otherwise
from a stream of its own. The HELLO's ``observation_params`` tell an sfbench client or benchmark the
image size, the policy's name, its checkpoint id (which key its records) and ``noise: keyed``.
"""
from __future__ import annotations

import copy
import hashlib
from collections import deque

import numpy as np
from vla_eval.model_servers.predict import PredictModelServer

from robustbench_sf.api import kind_of
from robustbench_sf.rollout.seeding import EpisodeStreams
from robustbench_sf.run.wire import RNG_FIELD, check_max_batch, rng_from_state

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
    """See the module docstring. ``checkpoint``: the id records are keyed by (the file's hash). A
    stateless policy (``Kind.batches``) is shared and concurrent sessions' observations are answered
    by vla-eval's batched dispatch (``max_batch``, ``max_wait_s`` s; one ``act_batch`` per round);
    a stateful one is copied per session."""

    def __init__(self, policy, checkpoint: str = "none", max_batch: int = 16, max_wait_s: float = 0.002):
        self.shared = kind_of(policy).batches  # stateless: one object serves every session, batched
        super().__init__(max_batch_size=check_max_batch(max_batch) if self.shared else 1, max_wait_time=max_wait_s)
        self.policy, self.checkpoint = policy, checkpoint
        self.size = (getattr(policy, "train_meta", {}) or {}).get("image_size")
        self.sessions: dict[str, _Session] = {}
        self.tasks: dict[str, dict] = {}

    def get_observation_params(self) -> dict:
        params = {"policy": self.policy.name, "checkpoint": self.checkpoint, "noise": "keyed"}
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
        """The episode's keyed stream when the task carries it (sfbench's client) or names its key
        (sfbench's benchmark), else one of the server's own."""
        if isinstance(task.get(RNG_FIELD), str):
            return rng_from_state(task[RNG_FIELD])
        if all(k in task for k in KEY_FIELDS):
            return EpisodeStreams(int(task["seed"]), str(task["task"]), str(task["condition"]),
                                  int(task["episode_idx"])).policy()
        return np.random.default_rng(int(hashlib.sha256(str(episode_id).encode()).hexdigest()[:16], 16))

    def predict_batch(self, obs_batch: list, ctx_batch: list) -> list:
        """One action (7,) per observation; the sessions whose chunk is spent get new chunks from one
        ``act_batch`` call when the policy is shared (stateless), else one ``act`` each."""
        sessions = [self._observe(obs, ctx) for obs, ctx in zip(obs_batch, ctx_batch)]
        due = [(s, w) for s, w in sessions if w is not None]
        if len(due) > 1 and self.shared:
            chunks = self.policy.act_batch([w for _, w in due], [s.rng for s, _ in due])
        else:
            chunks = [s.policy.act(w, s.rng) for s, w in due]
        for (session, _), chunk in zip(due, chunks):
            session.chunk, session.k = np.asarray(chunk, dtype=np.float32), 0
        actions = []
        for session, _ in sessions:
            action = session.chunk[session.k]
            session.k += 1
            session.history.append(action)
            actions.append({"actions": action})
        return actions

    async def on_observation(self, obs: dict, ctx) -> None:
        self._checked(obs)  # a malformed observation fails alone, before it joins a batch
        await super().on_observation(obs, ctx)

    def _checked(self, obs: dict) -> tuple:
        """The observation's image (S, S, 3) uint8 and state (7,) float32, or a one-line ValueError."""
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
        return image, state

    def _observe(self, obs: dict, ctx) -> tuple:
        """The session of ``ctx`` with ``obs`` appended, and the window to act on when its chunk is
        spent (else None)."""
        image, state = self._checked(obs)
        session = self.sessions.get(ctx.session_id)
        if session is None:
            policy = self.policy if self.shared else copy.deepcopy(self.policy)
            session = self.sessions[ctx.session_id] = _Session(
                policy, self._rng(self.tasks.get(ctx.session_id, {}), ctx.episode_id), image, state)
        else:
            session.images.append(image)
            session.states.append(state)
        if session.chunk is not None and session.k < min(session.policy.n_action_steps, len(session.chunk)):
            return session, None
        return session, {"images": np.stack(session.images), "states": np.stack(session.states),
                         "history": np.stack(session.history), "instruction": str(obs.get("task_description") or "")}


def serve_vla_eval(policy, host: str, port: int, checkpoint: str, on_ready=None, max_batch: int = 16) -> None:
    """Serve ``policy`` with vla-eval's server until interrupted; ``on_ready(address)`` once listening."""
    import anyio
    from vla_eval.model_servers.serve import serve_async

    async def main() -> None:
        async with anyio.create_task_group() as tg:
            bound = await tg.start(serve_async, SfbenchModelServer(policy, checkpoint, max_batch), host, port)
            if on_ready is not None:
                on_ready(f"ws://{host}:{bound}")

    anyio.run(main)


class VlaEvalServerThread:
    """``SfbenchModelServer`` served from a daemon thread of this process (for tests, benchmarks and
    notebooks, as ``PolicyServer.start()``): ``address`` once started, ``shutdown()`` stops it."""

    def __init__(self, policy, host: str = "127.0.0.1", port: int = 0, checkpoint: str = "none",
                 max_batch: int = 16, max_wait_s: float = 0.002):
        import queue
        import threading

        import anyio
        from vla_eval.model_servers.serve import serve_async

        server = SfbenchModelServer(policy, checkpoint, max_batch, max_wait_s)
        ready, self._stop = queue.Queue(), threading.Event()

        async def main() -> None:
            async with anyio.create_task_group() as tg:
                ready.put(await tg.start(serve_async, server, host, port))
                await anyio.to_thread.run_sync(self._stop.wait)
                tg.cancel_scope.cancel()
        self._thread = threading.Thread(target=anyio.run, args=(main,), daemon=True)
        self._thread.start()
        self.address = f"ws://{host}:{ready.get(timeout=60)}"

    def shutdown(self) -> None:
        self._stop.set()
        self._thread.join(10)
