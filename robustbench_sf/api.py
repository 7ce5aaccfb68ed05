"""The contracts plugins implement, owned by the core: import them from here.

    ACTION_DIM, STATE_DIM   the action (7,) and proprioceptive state (7,) sizes
    Policy                  the policy adapter interface (the window in, an action chunk out)
    TrainablePolicy         a Policy the core trains (``sfbench train``): config, model, normalisers
    Kind, kind_of           what a policy class is (trainable, privileged, batching, control, ...)
    Task, Env               what the core and the perturbations call on a task and its simulator
    Perturbation            the perturbation hooks (frozen dataclass of parameters)

The observation window a policy receives once per re-plan:
    images   uint8   (n_obs_steps, H, W, 3)   the last n_obs_steps camera frames, oldest first
    states   float32 (n_obs_steps, 7)         eef position (m, world), eef rotation vector relative to
                                              the nominal gripper-down frame (rad), gripper opening (m)
    history  float32 (T_h, 7)                 the last T_h executed actions, oldest first (the
                                              runner owns this buffer; padded with "hold" actions)
    instruction  str                          the task in words (``task_instruction``), the same for
                                              every window of a task; policies that do not read text ignore it
and it returns a chunk (T_p, 7) of absolute eef pose + gripper actions; the runner executes the
first n_action_steps of it, then re-plans. Privileged fields never reach a policy.

Perturbation hooks return the parameters they drew (JSON-able dict), recorded with the episode:
    on_model(env, rng)    before the episode, on the model (textures, lights)
    on_reset(env, rng)    after the task placed its objects (joints, object placement)
    on_step(env, t, rng)  before control step ``t`` (mid-rollout changes)
    undo(env)             restore what ``on_model`` changed, without rebuilding the env

Task plugins subclass ``robustbench_sf.tasks.base.Task`` (it needs the simulator, so it is not
imported here; ``Task`` below is the contract it meets, checked for every registered task in
tests/test_contracts.py); the normaliser and EMA the core's training loop uses live in
``robustbench_sf.train.normalizer`` and ``robustbench_sf.train.ema``.
"""
from __future__ import annotations

import math
import weakref
from abc import ABC, abstractmethod
from dataclasses import asdict, dataclass, fields
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

ACTION_DIM = 7
STATE_DIM = 7
EEF_NOMINAL_FRAME = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
"""The nominal end-effector frame (columns: the site's x, y, z axes in world coordinates: gripper
pointing straight down, fingers opening along world y); states' rotation vectors are relative to it."""


GRIPPER_OPEN = -1.0
"""The gripper command (-1..1) of an open gripper."""


def task_instruction(task) -> str:
    """The task in words, as a person would tell the robot: the task class's ``instruction``, else
    the first line of its module's docstring without the ``name:`` prefix ("push_cube: push a 4 cm
    cube into ..." -> "push a 4 cm cube into ..."), else its name. ``task``: a task or its class."""
    import sys

    cls = task if isinstance(task, type) else type(task)
    text = getattr(cls, "instruction", "") or ""
    if not text:
        doc = (getattr(sys.modules.get(cls.__module__), "__doc__", None) or "").strip()
        text = doc.splitlines()[0].strip().rstrip(".") if doc else ""
        name = getattr(cls, "name", "")
        if name and text.startswith(f"{name}:"):
            text = text[len(name) + 1:].strip()
    return text or getattr(cls, "name", cls.__name__)


def hold_action(state: np.ndarray, action_center: np.ndarray | None = None) -> np.ndarray:
    """(7,) float32 history padding for an episode starting at ``state`` (7,): the eef position,
    and rotation + gripper from ``action_center`` (the mid-range of the training actions, so the
    padding lies inside the training distribution); without it, the measured rotation and an open
    gripper (scripted policies)."""
    if action_center is None:
        return np.concatenate([state[:6], [GRIPPER_OPEN]]).astype(np.float32)
    return np.concatenate([state[:3], np.asarray(action_center)[3:7]]).astype(np.float32)


class Policy(ABC):
    """Base class of every policy adapter (learned, scripted or foreign)."""

    name: ClassVar[str] = "policy"
    n_obs_steps: int = 1
    history_steps: int = 8  #: T_h
    horizon: int = 8  #: T_p
    n_action_steps: int = 8
    inference_steps: int = 0  #: network evaluations per act() (0 = not a generative model)
    trainable: ClassVar[bool] = False
    """True for policies the core can train (``sfbench train``): they provide ``config_cls`` and
    ``build_model`` (``robustbench_sf.policies.torch_policy.TorchPolicy`` does)."""
    privileged: ClassVar[bool] = False
    """True for scripted checks that read the simulator (the runner then hands them the env)."""
    batches: ClassVar[bool] = False
    """True if ``act_batch`` answers several episodes' windows in one call and ``act`` keeps no
    per-episode state (``reset`` does nothing): the runner then steps ``--batch`` episodes in
    lockstep and asks once per round. False: episodes run one at a time."""
    control: ClassVar[bool] = False
    """True for a vision-necessity control (it never sees the image): its rows say "(control)"."""
    ablation: ClassVar[bool] = False
    """True for an ablation variant: a row only of the tables whose layout lists it."""
    remote: ClassVar[bool] = False
    """True for an adapter to a policy server: the server's handshake says what it is."""

    @classmethod
    def summary(cls, config: dict | None = None) -> dict:
        """What ``sfbench list`` and a table row show (steps, window sizes, kind), without building
        any network; ``config``: a checkpoint header's config (a trainable policy reads it there)."""
        kind = "privileged check" if cls.privileged else "baseline"
        return {"steps": cls.inference_steps, "T_h": cls.history_steps, "T_p": cls.horizon,
                "n_action_steps": cls.n_action_steps, "kind": kind}

    def reset(self) -> None:
        """Called at the start of every episode, after the scene is reset and perturbed."""

    def pad_action(self, state: np.ndarray) -> np.ndarray:
        """(7,) action that fills the executed-action history at episode start, from the first
        ``state`` (7,). Default: hold the measured pose, gripper open. Trained policies pad with
        their training actions' mid-range (what their demos were padded with)."""
        return hold_action(state)

    @abstractmethod
    def act(self, window: dict, rng: np.random.Generator) -> np.ndarray:
        """(T_p, 7) float32 action chunk for ``window`` (see module docstring); noise from ``rng``."""

    def act_batch(self, windows: list[dict], rngs: list[np.random.Generator]) -> list[np.ndarray]:
        """One (T_p, 7) chunk per window, window i's noise from ``rngs[i]`` (each episode's own
        stream). Default: ``act`` on each in turn; a policy that sets ``batches`` overrides it with
        one batched forward pass."""
        return [self.act(w, r) for w, r in zip(windows, rngs)]



class TrainablePolicy(Policy):
    """A policy the core's training loop trains and its checkpoints restore (``trainable``)."""

    trainable: ClassVar[bool] = True
    config_cls: ClassVar[type]
    """The config dataclass; every field is a hyperparameter a profile or ``--set`` may change."""
    pinned_config: ClassVar[dict] = {}
    """Config fields a variant fixes (no override may change them)."""
    config: Any
    """This instance's config (a ``config_cls``)."""
    model: Any
    """The torch module: ``loss(batch) -> scalar tensor``, ``state_dict()``, ``load_state_dict()``."""
    action_norm: Any
    """``robustbench_sf.train.normalizer.MinMaxNormalizer`` of the actions (fitted by the training loop)."""
    state_norm: Any
    """The same for the proprioceptive states."""
    train_meta: dict
    """What the checkpoint header says about its training (task, image size, epochs, demo hash)."""

    @abstractmethod
    def train_batch(self, windows: dict) -> dict:
        """A batch of training windows (``robustbench_sf.train.data``) -> the model's ``loss`` input."""


@runtime_checkable
class Env(Protocol):
    """The simulator of one task, as the episode loop, the demos and the perturbations use it.
    Positions in metres (world frame), quaternions (w, x, y, z), joint angles in radians."""

    def reset(self, rng: np.random.Generator, arm_qpos: np.ndarray | None = None) -> dict: ...
    def step(self, action: np.ndarray, privileged: bool = True) -> dict: ...
    def apply(self, action: np.ndarray) -> None: ...
    def observe(self, privileged: bool = True) -> dict: ...
    def is_success(self) -> bool: ...
    def is_unstable(self) -> bool: ...
    def close(self) -> None: ...
    def sim_state(self) -> np.ndarray: ...
    def set_sim_state(self, state: np.ndarray) -> None: ...
    def render_state(self) -> np.ndarray: ...
    def arm_qpos(self) -> np.ndarray: ...
    def set_arm_qpos(self, qpos: np.ndarray) -> None: ...
    def arm_joint_limits(self) -> np.ndarray: ...
    def body_pose(self, name: str) -> np.ndarray: ...
    def set_object_pose(self, name: str, pos: np.ndarray, quat: np.ndarray | None = None) -> None: ...
    def object_geom_ids(self, name: str) -> np.ndarray: ...
    def background_textures(self) -> dict[str, int]: ...
    def texture_view(self, texid: int) -> np.ndarray: ...
    def model_xml(self) -> str: ...


@runtime_checkable
class Task(Protocol):
    """A task plugin (``robustbench_sf.tasks.base.Task`` implements it): ``config`` holds its
    horizon, image size, camera, nominal placement and ``workspace``; ``version`` is part of every
    condition's definition id, so changing what the task does bumps it."""

    target_object: ClassVar[str]
    version: ClassVar[int]

    def make_env(self, image_size: int | None = None) -> Env: ...
    def make_expert(self) -> Any: ...
    def reset_scene(self, env: Env, rng: np.random.Generator) -> dict: ...
    def is_success(self, env: Env) -> bool: ...


@dataclass(frozen=True)
class Kind:
    """What a policy class is, read from its class attributes (see ``Policy``); one record instead
    of loose flags, and all False for a name no longer registered (old records)."""
    trainable: bool = False
    privileged: bool = False
    batches: bool = False
    control: bool = False
    ablation: bool = False
    remote: bool = False


def kind_of(policy) -> Kind:
    """The ``Kind`` of a policy class or instance (None: the empty kind)."""
    if policy is None:
        return Kind()
    return Kind(**{f.name: bool(getattr(policy, f.name, False)) for f in fields(Kind)})


@dataclass(frozen=True)
class Perturbation:
    """Base class; subclasses are frozen dataclasses whose fields are the perturbation's parameters."""

    name: ClassVar[str] = "none"
    changes_physics: ClassVar[bool] = False
    """True if the perturbation touches the simulator state (not only how it looks)."""
    acts_mid_rollout: ClassVar[bool] = False
    """True if ``on_step`` changes something during the rollout."""
    limits: ClassVar[dict[str, tuple[float, float]]] = {}
    """Parameter -> (low, high), inclusive: checked when the perturbation is built, so a bad
    condition fails in one line before any episode runs."""
    changes: ClassVar[tuple[str, ...] | None] = None
    """What it may change, of ``image``, ``arm`` (joint positions), ``target`` (the task's object
    pose), ``others`` (every other object's pose), ``timing`` (when the policy's actions take
    effect: ``delay_steps``); None: ``image`` alone, or the four scene observables when
    ``changes_physics``. ``sfbench selftest`` checks it changes these and nothing else."""
    dose: ClassVar[str | None] = None
    """The numeric parameter that sets how strong it is (``sfbench sweep`` varies it); 0 must be
    the identity unless ``identity`` says otherwise."""
    dose_max: ClassVar[float | None] = None
    """The largest dose the benchmark uses (the expert must still succeed there)."""
    identity: ClassVar[dict | None] = None
    """Parameters under which it changes nothing (default: ``{dose: 0}``)."""

    def __post_init__(self) -> None:
        if type(self) is not Perturbation and self.name in ("", "none"):
            raise ValueError(f"{type(self).__name__} has no name: set the class attribute `name` (records and "
                             f"random streams are keyed by it)")
        self.validate()

    def validate(self) -> None:
        """Raise ValueError (one line) for a parameter of the wrong type, non-finite or outside
        ``limits``. Numeric fields (those with a numeric default) must be real numbers; None is
        accepted where the default is None. Subclasses add cross-field checks."""
        for f in fields(self):
            value, default = getattr(self, f.name), f.default
            if value is None and default is None:
                continue
            numeric = isinstance(default, (int, float)) and not isinstance(default, bool) or f.name in self.limits
            if not numeric:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"{self.name}: {f.name} must be a number, got {value!r}")
            if isinstance(default, int) and not isinstance(default, bool) and not isinstance(value, int):
                raise ValueError(f"{self.name}: {f.name} must be an integer, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"{self.name}: {f.name} must be finite, got {value!r}")
            lo, hi = self.limits.get(f.name, (-math.inf, math.inf))
            if not lo <= value <= hi:
                raise ValueError(f"{self.name}: {f.name}={value!r} is outside [{lo}, {hi}]")

    def params(self) -> dict[str, Any]:
        return asdict(self)

    def saved(self, env) -> dict:
        """This perturbation's own note of what it changed on ``env``, for ``undo`` (kept on the
        perturbation, per env, never on the env). Fill it in ``on_model`` only where a key is
        absent (so a repeated on_model keeps the untouched originals); ``forget(env)`` after undo."""
        notes = self.__dict__.get("_saved")
        if notes is None:
            notes = weakref.WeakKeyDictionary()
            object.__setattr__(self, "_saved", notes)  # frozen dataclass; not a parameter
        return notes.setdefault(env, {})

    def forget(self, env) -> None:
        self.__dict__.get("_saved", {}).pop(env, None)

    def on_model(self, env, rng: np.random.Generator) -> dict:
        return {}

    def on_reset(self, env, rng: np.random.Generator) -> dict:
        return {}

    def on_step(self, env, t: int, rng: np.random.Generator) -> dict:
        return {}

    def on_observation(self, obs: dict, rng: np.random.Generator) -> dict:
        """What the policy's sensors report: ``obs`` (``image`` uint8 (H, W, 3), ``state`` float32
        (7,)) after rendering, before the policy sees it (sensor noise). Return the observation to
        use (a new dict; never edit the arrays in place); the default changes nothing and draws
        nothing. ``rng``: this perturbation's own observation stream for the episode."""
        return obs

    def delay_steps(self) -> int:
        """Control steps the env advances, holding the last executed action, each time the policy
        is asked for a new chunk (an inference delay: the scene moves on while the model
        computes). 0 for every perturbation that does not delay; the episode adds them up."""
        return 0

    def undo(self, env) -> None:
        return None
