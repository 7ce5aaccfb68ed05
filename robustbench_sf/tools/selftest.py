"""``sfbench selftest --perturbation NAME``: does a perturbation do what it says, and only that?

Works for any registered perturbation, a plugin's included, from what its class declares
(``api.Perturbation``: ``changes``, ``dose``, ``identity``, ``dose_max``). On ``episodes`` scene
keys of a task:

1. identity: with its ``identity`` parameters (no change) every observable at every step of an
   open-loop rollout, and the expert's records (success, steps, trajectory digest), equal level 0's;
2. declared changes only: under its default parameters, driven by the same open-loop actions as at
   level 0, only the observables it declares (``image``, ``arm``, ``target``, ``others``) ever
   differ from level 0, and at least one of them does in some episode;
3. feasible: the scripted expert succeeds in >= 90 % of episodes at the largest dose (``dose_max``),
   so the range is a robustness test, not an infeasible scene;
4. repeatable: the same keys run twice give bit-identical expert records.

Open loop: each step's action is the level-0 episode's hold action (stay where the arm started),
the same in both runs, so a difference can only come from the perturbation.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
from pathlib import Path

import numpy as np

from robustbench_sf.errors import SfbenchError

OBSERVABLES = ("image", "arm", "target", "others")
CHANGES = (*OBSERVABLES, "timing")
"""What a perturbation may declare: the scene's observables, or ``timing`` (``delay_steps``: seen
in the expert's closed loop, never in the open-loop scene)."""
EXPERT_MIN = 0.90


def _observe(env, ep=None) -> dict[str, np.ndarray]:
    """The observables; the image as the policy's sensors report it (``ep.sense``) when ``ep``."""
    target = env.task.target_object
    obs = env.observe(privileged=False)
    if ep is not None:
        obs = ep.sense(obs)
    others = [env.body_pose(o.name) for o in env.objects if o.name != target]
    return {"image": obs["image"], "arm": env.arm_qpos(), "target": env.body_pose(target),
            "others": np.concatenate(others) if others else np.zeros(0)}


def _open_loop(env, streams, perturbations, steps: int,
               action: np.ndarray | None = None) -> tuple[list[dict], np.ndarray]:
    """Observables after reset and after each of ``steps`` steps of ``action`` (default: hold where
    the arm starts); returns them and the action used."""
    from robustbench_sf.api import hold_action
    from robustbench_sf.rollout.episode import PerturbedEpisode

    ep = PerturbedEpisode(env, streams, perturbations)
    obs = ep.start()
    action = hold_action(obs["state"]) if action is None else action
    seen = [_observe(env, ep)]
    try:
        for t in range(steps):
            if ep.before_step(t):
                seen[-1] = _observe(env, ep)
            env.step(action, privileged=False)
            seen.append(_observe(env, ep))
    finally:
        ep.end()
    return seen, action


def _differing(a: list[dict], b: list[dict], atol: float = 1e-9) -> set[str]:
    out = set()
    for x, y in zip(a, b):
        for k in OBSERVABLES:
            if x[k].shape != y[k].shape or not np.allclose(x[k], y[k], atol=atol, rtol=0):
                out.add(k)
    return out


def _expert(env, streams, perturbations) -> dict:
    from robustbench_sf.protocol.definition import current
    from robustbench_sf.registry import POLICIES
    from robustbench_sf.rollout.episode import run_episode

    expert = current().expert
    if expert is None:
        raise SfbenchError(f"protocol {current().name!r} names no expert policy to check scenes with")
    rec = run_episode(env, POLICIES.get(expert)(), streams, perturbations)  # through the registry
    return {k: rec[k] for k in ("success", "steps", "failure", "actions_digest", "scene_fingerprint")}


def _trajectory(record: dict) -> tuple:
    """What an episode did (not what was drawn: an identity setting still records its draws)."""
    return record["success"], record["steps"], record["failure"], record["actions_digest"]


def selftest(name: str, task: str, episodes: int = 5, seed: int = 42) -> list[dict]:
    """Run the four checks; returns one row per check: {"check", "ok", "detail"}. A perturbation
    whose own code raises, or whose declared dose is not a number, is a one-line SfbenchError."""
    try:
        return _selftest(name, task, episodes, seed)
    except SfbenchError:
        raise
    except Exception as exc:  # the plugin's own code: its bug, reported in one line with where it was raised
        import traceback
        frame = traceback.extract_tb(exc.__traceback__)[-1]
        raise SfbenchError(f"perturbation '{name}' raised {type(exc).__name__}: {exc} (at {Path(frame.filename).name}"
                           f":{frame.lineno}, in {frame.name}) during its selftest") from None


def _check_dose(name: str, cls, default) -> None:
    """A declared dose names a numeric parameter, and ``dose_max`` is a number of the same kind."""
    dose = getattr(cls, "dose", None)
    if not dose:
        return
    if not hasattr(default, dose):
        raise SfbenchError(f"perturbation '{name}' declares dose '{dose}', which is not one of its parameters")
    for what, value in ((dose, getattr(default, dose)), ("dose_max", getattr(cls, "dose_max", 0.0))):
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
            raise SfbenchError(f"perturbation '{name}': {what} must be a finite number, got {value!r}")


def _selftest(name: str, task: str, episodes: int, seed: int) -> list[dict]:
    from robustbench_sf.registry import PERTURBATIONS
    from robustbench_sf.rollout.seeding import EpisodeStreams
    from robustbench_sf.train.demos import make_task

    if episodes < 1:
        raise SfbenchError(f"--episodes must be positive, got {episodes}")
    cls = PERTURBATIONS.get(name, allow_import=True)
    changes = set(getattr(cls, "changes", None) or (OBSERVABLES if cls.changes_physics else ("image",)))
    unknown = changes - set(CHANGES)
    if unknown:
        raise SfbenchError(f"perturbation '{name}' declares unknown changes {sorted(unknown)}; valid: {CHANGES}")
    default = cls()
    _check_dose(name, cls, default)
    env = make_task(task, image_size=64).make_env()
    steps = int(getattr(env.config, "displace_step", 40)) + 5
    keys = [EpisodeStreams(seed, task, "selftest", i) for i in range(episodes)]
    rows = []
    try:
        base, base_expert, actions = [], [], []
        for k in keys:
            seen, action = _open_loop(env, k, [], steps)
            base.append(seen)
            actions.append(action)
            base_expert.append(_expert(env, k, []))
        identity = getattr(cls, "identity", None)
        if identity is None and getattr(cls, "dose", None):
            identity = {cls.dose: type(getattr(default, cls.dose))(0)}  # an integer dose stays an integer
        if identity:
            ident = dataclasses.replace(default, **identity)
            bad = [i for i, k in enumerate(keys)
                   if _differing(base[i], _open_loop(env, k, [ident], steps, actions[i])[0])
                   or _trajectory(_expert(env, k, [ident])) != _trajectory(base_expert[i])]
            rows.append({"check": f"identity ({', '.join(f'{p}={v}' for p, v in identity.items())}) equals level 0",
                         "ok": not bad, "detail": f"{episodes - len(bad)}/{episodes} episodes identical"
                         + (f" (differs at episodes {bad})" if bad else "")})
        else:
            rows.append({"check": "identity equals level 0", "ok": True,
                         "detail": "skipped: the perturbation declares no identity setting (`identity`/`dose`)"})
        seen: set[str] = set()
        for i, k in enumerate(keys):
            seen |= _differing(base[i], _open_loop(env, k, [default], steps, actions[i])[0])
            if "timing" in changes and _trajectory(_expert(env, k, [default])) != _trajectory(base_expert[i]):
                seen.add("timing")  # the expert's closed loop ran differently under the same scene
        extra, none = seen - changes, not (seen & changes)
        rows.append({"check": f"changes only what it declares ({', '.join(sorted(changes))})",
                     "ok": not extra and not none,
                     "detail": (f"also changed: {', '.join(sorted(extra))}" if extra else
                                "changed nothing it declares in any episode" if none else
                                f"changed: {', '.join(sorted(seen))}")})
        dose = getattr(cls, "dose", None)
        top = dataclasses.replace(default, **{dose: getattr(cls, "dose_max", getattr(default, dose))}) if dose \
            else default
        top_records = [_expert(env, k, [top]) for k in keys]
        rate = float(np.mean([r["success"] for r in top_records]))
        what = f"{dose}={getattr(top, dose)}" if dose else "default parameters"
        rows.append({"check": f"expert >= {100 * EXPERT_MIN:.0f} % at the largest dose ({what})",
                     "ok": rate >= EXPERT_MIN, "detail": f"expert {100 * rate:.0f} % of {episodes}"})
        again = [_expert(env, k, [top]) for k in keys]
        rows.append({"check": "repeated runs are bit-identical", "ok": again == top_records,
                     "detail": f"{sum(a == b for a, b in zip(again, top_records))}/{episodes} identical records"})
    finally:
        env.close()
    return rows
