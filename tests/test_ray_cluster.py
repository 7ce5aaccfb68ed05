"""Against a real Ray head (`ray start --head` in its own processes, not `ray.init()` in this one; the
suite's one Ray instance): `sfbench run --backend ray --address HOST:PORT`, and `run(backend="ray")`
called in-process, record what the local backend records, the
videos its workers record come back to the driver, and a policy that aborts or hangs at the
default batch is the same recorded fault as on the local backend, within the documented limit."""
import os
import socket
import subprocess
import sys

import pandas as pd
import pytest
from short_tasks import SHORT_TASK

from robustbench_sf.store.results import ResultsStore

DETERMINISTIC = ["condition", "policy", "seed", "episode", "success", "steps", "failure", "params"]
RAY_CLI = [sys.executable, "-c", "import sys; from ray.scripts.scripts import main; sys.exit(main())"]
os.environ["RAY_AUTH_MODE"] = "disabled"  # the head's mode (Ray 2.61+ wants a token otherwise), for this
# process's own driver too: Ray reads it once, when first imported, before any test of this module runs


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def records(root):
    frame = ResultsStore(root).read()
    return frame.sort_values(["seed", "episode"])[DETERMINISTIC].reset_index(drop=True)


def sfbench(*args, env, cwd):
    cwd.mkdir(parents=True, exist_ok=True)
    return subprocess.run([sys.executable, "-m", "robustbench_sf", *args], capture_output=True, text=True, env=env,
                          timeout=900, cwd=cwd)


def stop_own_ray(temp_dir: str) -> None:
    """Stop the Ray processes of this test's head only: those whose command line names its own
    temp dir (never `ray stop`, which stops every Ray process on the machine, a user's included)."""
    import psutil

    ours = []
    for proc in psutil.process_iter(["cmdline"]):
        try:
            if any(temp_dir in part for part in proc.info["cmdline"] or []):
                ours += [proc, *proc.children(recursive=True)]
        except psutil.Error:
            continue
    for proc in ours:
        try:
            proc.terminate()
        except psutil.Error:
            pass
    _, alive = psutil.wait_procs(ours, timeout=5)
    for proc in alive:
        try:
            proc.kill()
        except psutil.Error:
            pass


@pytest.fixture(scope="module")
def ray_head():
    """One head for the module's tests (started once: ~20-40 s on 2 cores)."""
    pytest.importorskip("ray")
    import shutil
    import tempfile

    port, client_port = free_port(), free_port()
    temp_dir = tempfile.mkdtemp(prefix="sfbray", dir="/tmp")  # short: Ray's socket paths must fit in 107 bytes
    env = {**os.environ, "RAY_AUTH_MODE": "disabled", "MUJOCO_GL": "egl",  # Ray 2.61+ wants a token otherwise
           # the head's workers import the test's faulty policies (they inherit the head's environment)
           "PYTHONPATH": os.pathsep.join([os.path.dirname(__file__), os.getcwd()])}
    start = subprocess.run([*RAY_CLI, "start", "--head", f"--port={port}", "--node-ip-address=127.0.0.1",
                            "--num-cpus=2", "--include-dashboard=false", "--disable-usage-stats",
                            f"--ray-client-server-port={client_port}", f"--temp-dir={temp_dir}"],
                           capture_output=True, text=True, env=env, timeout=180)
    try:
        assert start.returncode == 0, start.stdout + start.stderr
        yield f"127.0.0.1:{port}", f"ray://127.0.0.1:{client_port}", env
    finally:
        stop_own_ray(temp_dir)
        shutil.rmtree(temp_dir, ignore_errors=True)


def test_a_real_head_records_what_the_local_backend_records_and_returns_videos(ray_head, tmp_path):
    address, client, env = ray_head
    common = ["run", "--task", SHORT_TASK, "--policy", "expert", "-c", "pos", "--seeds", "42", "--episodes", "2",
              "--profile", "test", "--record", "1", "--results", "runs"]  # relative: the workers' cwd is not ours
    local = sfbench(*common, env=env, cwd=tmp_path / "local")
    assert local.returncode == 0, local.stderr
    remote = sfbench(*common, "--backend", "ray", "--address", address, env=env, cwd=tmp_path / "ray")
    assert remote.returncode == 0, remote.stdout + remote.stderr
    assert "2 episodes run" in remote.stdout, remote.stdout
    pd.testing.assert_frame_equal(records(tmp_path / "ray" / "runs"), records(tmp_path / "local" / "runs"))
    videos = sorted(p.relative_to(tmp_path / "ray") for p in (tmp_path / "ray" / "videos").rglob("*.mp4"))
    assert videos == sorted(p.relative_to(tmp_path / "local") for p in (tmp_path / "local" / "videos").rglob("*.mp4"))
    assert videos and all((tmp_path / "ray" / v).stat().st_size > 1000 for v in videos)
    # the same through Ray Client (ray://, the `ray` extra installs it)
    client_run = sfbench(*common, "--backend", "ray", "--address", client, env=env, cwd=tmp_path / "client")
    assert client_run.returncode == 0, client_run.stdout + client_run.stderr
    pd.testing.assert_frame_equal(records(tmp_path / "client" / "runs"), records(tmp_path / "local" / "runs"))
    assert sorted(p.relative_to(tmp_path / "client") for p in (tmp_path / "client" / "videos").rglob("*.mp4")) == videos


def test_the_ray_backend_called_in_process_gives_the_local_records_and_ships_checkpoints(ray_head, tmp_path):
    """``run(backend="ray", address=...)`` from this process against the module's head (the one
    Ray instance the suite starts) records what the local backend records."""
    from robustbench_sf.protocol.profiles import get_profile
    from robustbench_sf.registry import POLICIES
    from robustbench_sf.run.runner import RunSpec, run
    from robustbench_sf.train.checkpoint import save_policy

    address, _, _ = ray_head
    same = ["task", "condition", "definition", "policy", "checkpoint", "seed", "episode", "success", "success_end",
            "steps", "failure", "params", "scene_fingerprint", "actions_digest"]

    def spec(results, **kw):
        return RunSpec(**{**dict(task=SHORT_TASK, conditions=("pos",), policies=("expert",), seeds=(42, 43),
                                 episodes=2, profile="test", results=str(results)), **kw})

    def frame(results):
        return ResultsStore(results).read().sort_values(["condition", "seed", "episode"])[same].reset_index(drop=True)

    run(spec(tmp_path / "local"), workers=1, progress=False)  # the expert ends its episodes early
    out = run(spec(tmp_path / "ray"), workers=2, progress=False, backend="ray", address=address)
    assert out["ran"] == 4
    pd.testing.assert_frame_equal(frame(tmp_path / "local"), frame(tmp_path / "ray"))
    again = run(spec(tmp_path / "ray"), workers=2, progress=False, backend="ray", address=address)
    assert again["ran"] == 0 and again["skipped"] == 4
    # a checkpoint travels through Ray's object store (workers need no copy of the file) and is
    # checked against the hash the driver planned with
    cls = POLICIES.get("fm_dit")
    ckpt = save_policy(cls(**get_profile("test").policy_overrides(cls)), tmp_path / "fm.safetensors",
                       train_meta={"task": SHORT_TASK})
    trained = dict(conditions=("level0",), policies=("fm_dit",), seeds=(42,), checkpoints={"fm_dit": str(ckpt)})
    run(spec(tmp_path / "local_fm", **trained), workers=1, progress=False)
    run(spec(tmp_path / "ray_fm", **trained), workers=2, progress=False, backend="ray", address=address)
    pd.testing.assert_frame_equal(frame(tmp_path / "local_fm"), frame(tmp_path / "ray_fm"))


def test_on_a_real_head_an_aborting_and_a_hanging_policy_at_the_default_batch_are_recorded_faults(ray_head, tmp_path):
    """Both bad policies in one run at the CLI's default batch: each one's lockstep block dies or
    is cancelled, its episodes run again one per task, and only the poisoned episodes are recorded
    as faults (the others are the random policy's records); the run exits 3 (faults), in about
    two limits of the hanging one (its block, then its poisoned episode alone). The suite's one
    check of Ray's fault containment (the local backend's is tests/test_faults.py)."""
    import time

    from faulty_policies import poisoned

    from robustbench_sf.rollout.seeding import EpisodeStreams

    address, _, env = ray_head
    limit, seed, eps = 30, 43, 2  # one poisoned episode (1); a healthy 40-step one took > 12 s on a loaded Ray worker
    bad = {i for i in range(eps) if poisoned(EpisodeStreams(seed, SHORT_TASK, "level0", i).policy())}
    assert 0 < len(bad) < eps
    t0 = time.perf_counter()
    out = sfbench("run", "--task", SHORT_TASK, "--policy", "faulty_policies:PoisonedAbortingPolicy", "--policy",
                  "faulty_policies:PoisonedHangingPolicy", "-c", "level0", "--seeds", str(seed), "--episodes", str(eps),
                  "--profile", "test", "--episode-timeout", str(limit), "--results", "runs", "--backend", "ray",
                  "--address", address, env=env, cwd=tmp_path / "faults")
    elapsed = time.perf_counter() - t0
    assert out.returncode == 3, out.stdout + out.stderr
    rows = ResultsStore(tmp_path / "faults" / "runs").read()
    assert len(rows) == 2 * eps
    for policy, reason in (("poisoned_aborting", "worker died"), ("poisoned_hanging", f"timed out after {limit} s")):
        mine = rows[rows["policy"] == policy]
        faulted = mine[mine["failure"] != ""]
        assert set(faulted["episode"]) == bad, list(mine["failure"])
        assert faulted["failure"].str.contains(reason).all(), list(faulted["failure"])
    assert elapsed < limit * (1 + len(bad)) + 150, elapsed


class FlakyRay:
    """Stands in for the ``ray`` module: its first ``refusals`` inits fail as Ray Client's proxier
    does when it loses the server it forked (ray-project/ray#63202)."""

    def __init__(self, refusals: int):
        self.refusals, self.calls = refusals, []

    def init(self, **kwargs):
        self.calls.append(kwargs["address"])
        if len(self.calls) <= self.refusals:
            raise ConnectionAbortedError("Initialization failure from server:\npsutil.ZombieProcess: zombie (pid=1)")


def test_a_ray_client_connection_is_retried_when_the_server_refuses_it_and_reported_when_it_keeps_refusing():
    from robustbench_sf.errors import SfbenchError
    from robustbench_sf.run.ray_backend import connect

    flaky = FlakyRay(refusals=2)
    connect(flaky, "ray://127.0.0.1:1", workers=2, tries=3, wait_s=0)
    assert flaky.calls == ["ray://127.0.0.1:1"] * 3
    stubborn = FlakyRay(refusals=3)
    with pytest.raises(SfbenchError, match="refused the connection 3 times: psutil.ZombieProcess"):
        connect(stubborn, "ray://127.0.0.1:1", workers=2, tries=3, wait_s=0)
    assert len(stubborn.calls) == 3
    direct = FlakyRay(refusals=1)  # a GCS address (not Ray Client) is tried once
    with pytest.raises(SfbenchError):
        connect(direct, "127.0.0.1:6379", workers=2, tries=3, wait_s=0)
    assert direct.calls == ["127.0.0.1:6379"]
