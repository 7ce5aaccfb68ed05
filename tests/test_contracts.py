"""The core owns the contracts and imports no plugin: every task, policy and perturbation reaches it
through a registry; contract checks iterate the registries, not hand-written lists."""
import ast
import tempfile
from pathlib import Path

import numpy as np

import robustbench_sf
from robustbench_sf.api import ACTION_DIM, STATE_DIM, Env, Kind, Perturbation, Policy, Task, TrainablePolicy, kind_of
from robustbench_sf.registry import PERTURBATIONS, POLICIES, TASKS

CORE = Path(robustbench_sf.__file__).parent
PLUGIN_PACKAGES = ("robustbench_sf.tasks", "robustbench_sf.policies", "robustbench_sf.perturbations",
                   "robustbench_sf.protocols")


def imported_modules(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_the_core_imports_no_task_policy_or_perturbation_module():
    core_files = list(CORE.rglob("*.py"))  # the core's own files, not the mapped plugin folders
    assert len(core_files) > 20
    offenders = {str(p.relative_to(CORE)): sorted(m for m in imported_modules(p) if m.startswith(PLUGIN_PACKAGES))
                 for p in core_files}
    assert not {k: v for k, v in offenders.items() if v}, offenders


def test_dimensions_are_defined_once():
    import robustbench_sf.policies.base as policies_base
    import robustbench_sf.rollout.episode as episode
    import robustbench_sf.tasks.env as env
    assert episode.ACTION_DIM is ACTION_DIM and env.ACTION_DIM is ACTION_DIM and env.STATE_DIM is STATE_DIM
    assert policies_base.Policy is Policy


def test_every_registered_policy_honours_the_contract():
    from robustbench_sf.protocol.profiles import get_profile
    prof = get_profile("test")
    rng = np.random.default_rng(0)
    started = []
    try:
        _check_every_policy(prof, rng, started)
    finally:
        for proc in started:  # only the servers this test started, by pid
            proc.kill()
            proc.wait()


def _check_every_policy(prof, rng, started):
    for name, cls in POLICIES.items():
        assert issubclass(cls, Policy), name
        assert kind_of(cls).trainable == issubclass(cls, TrainablePolicy), f"{name}: trainable is TrainablePolicy"
        info = cls.summary()
        assert {"steps", "T_h", "T_p", "n_action_steps", "kind"} <= set(info), name
        if cls.privileged:
            assert callable(getattr(cls, "bind", None)), f"{name} is privileged without bind"
            continue
        if cls.remote:  # the adapter, talking to a scripted policy served on the wire it speaks
            from robustbench_sf.policies.base import RandomPolicy
            from robustbench_sf.run.openpi_wire import OpenpiServer
            from robustbench_sf.run.remote import PolicyServer
            servers = {"sfbench": PolicyServer, "openpi": OpenpiServer}
            if cls.wire == "vla-eval":  # vla-eval's own server, in its own process, when the test extra has it
                import importlib.util
                if importlib.util.find_spec("vla_eval") is None:
                    continue
                from test_vla_eval import start_vla_eval_server
                proc, address = start_vla_eval_server(Path(tempfile.mkdtemp()) / "seen.jsonl")
                started.append(proc)
                policy = cls(address)
            else:
                assert cls.wire in servers, f"{name} speaks an unknown wire {cls.wire!r}"
                policy = cls(servers[cls.wire](RandomPolicy()).start().address)
        else:
            policy = cls(**prof.policy_overrides(cls)) if cls.trainable else cls()
        n = policy.n_obs_steps
        window = {"images": rng.integers(0, 256, (n, prof.image_size, prof.image_size, 3), dtype=np.uint8),
                  "states": rng.normal(size=(n, STATE_DIM)).astype(np.float32),
                  "history": np.zeros((policy.history_steps, ACTION_DIM), np.float32)}
        policy.reset()
        chunk = np.asarray(policy.act(window, np.random.default_rng(1)))
        assert chunk.shape == (policy.horizon, ACTION_DIM) and np.all(np.isfinite(chunk)), name
        assert policy.pad_action(window["states"][0]).shape == (ACTION_DIM,), name


def test_every_registered_perturbation_builds_with_defaults_and_names_itself():
    for name, cls in PERTURBATIONS.items():
        p = cls()
        assert isinstance(p, Perturbation) and p.name == name, name
        assert set(p.params()) == {f.name for f in __import__("dataclasses").fields(p)}, name


def test_every_registered_task_has_a_config_an_expert_and_a_target():
    for name, cls in TASKS.items():
        task = cls()
        assert task.name == name and task.target_object
        assert task.config.horizon > 0 and len(task.config.workspace) == 4
        assert callable(task.make_expert)


def test_every_registered_task_says_what_it_asks_in_words():
    """A declared ``instruction``, or the first line of the task module's docstring without its
    ``name:`` prefix (a plugin task that declares none still gets a sentence, not its name)."""
    import sys

    from robustbench_sf.api import task_instruction
    for name, cls in TASKS.items():
        text = task_instruction(cls)
        assert text and not text.startswith(f"{name}:"), name
        if not getattr(cls, "instruction", ""):
            assert text in sys.modules[cls.__module__].__doc__.splitlines()[0], name


def test_every_registered_task_and_its_env_meet_the_typed_contracts():
    """``api.Task`` and ``api.Env`` list exactly what the core and the perturbations call."""
    for name, cls in TASKS.items():
        task = cls()
        assert isinstance(task, Task), name
        env = task.make_env(32)
        try:
            assert isinstance(env, Env), f"{name}'s env lacks a method of robustbench_sf.api.Env"
        finally:
            env.close()


def test_a_policy_kind_is_one_typed_record():
    assert kind_of(POLICIES.get("a2a_blind")) == Kind(trainable=True, batches=True, control=True)
    assert kind_of(POLICIES.get("expert")).privileged and kind_of(None) == Kind()
