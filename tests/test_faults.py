"""Faults inside a policy stay inside its episode: crashes, hangs and leaks in real spawned workers
are recorded as faults with their reason, the healthy episodes of the same run are recorded and
identical to a run without the bad policy, and a rerun does not retry faults unless asked."""
import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest
from short_tasks import SHORT_TASK

from robustbench_sf.errors import SfbenchError
from robustbench_sf.run.runner import RunSpec, run
from robustbench_sf.store.results import ResultsStore

DETERMINISTIC = ["condition", "policy", "seed", "episode", "success", "steps", "failure", "params"]


def spec(results, policies, **kw):
    base = dict(task=SHORT_TASK, conditions=("level0",), policies=policies, seeds=(42,), episodes=2,
                profile="test", results=str(results))
    return RunSpec(**{**base, **kw})


def records(results, policy=None):
    frame = ResultsStore(results).read(policy=policy)
    return frame.sort_values(["policy", "seed", "episode"])[DETERMINISTIC].reset_index(drop=True)


@pytest.fixture(scope="module")
def healthy(tmp_path_factory):
    """The random policy's records from a run without any bad policy (in-process)."""
    root = tmp_path_factory.mktemp("healthy")
    run(spec(root, ("random",)), progress=False, isolate=False)
    return records(root)


@pytest.mark.parametrize("bad, reason, limits", [
    ("faulty_policies:AbortingPolicy", "worker killed by SIGABRT", {}),
    ("faulty_policies:SegfaultingPolicy", "worker killed by SIGSEGV", {}),
    ("faulty_policies:HangingPolicy", "timed out after 20 s", {"episode_timeout": 20}),  # 10x a healthy
    # 40-step episode beside two busy jobs on 2 cores (10 s was exceeded by healthy ones under load)
    ("faulty_policies:LeakingPolicy", "over the 1500 MB ceiling", {"worker_memory_mb": 1500}),
])
def test_a_bad_policy_costs_its_own_episodes_only(tmp_path, healthy, bad, reason, limits):
    out = run(spec(tmp_path, ("random", bad), **limits), workers=2, progress=False)
    assert out["ran"] == 4 and out["failures"] == 2
    bad_rows = ResultsStore(tmp_path).read(policy=bad.split(":")[1].replace("Policy", "").lower())  # its `name`
    assert len(bad_rows) == 2 and bad_rows["failure"].str.contains(reason).all(), bad_rows["failure"].tolist()
    assert not bad_rows["success"].any()
    pd.testing.assert_frame_equal(records(tmp_path, "random"), healthy)


def test_one_worker_survives_a_crash_and_faults_are_not_retried_unless_asked(tmp_path, healthy):
    s = spec(tmp_path, ("faulty_policies:AbortingPolicy", "random"))
    out = run(s, workers=1, progress=False)
    assert out["failures"] == 2 and out["ran"] == 4
    pd.testing.assert_frame_equal(records(tmp_path, "random"), healthy)
    again = run(s, workers=1, progress=False)
    assert again["ran"] == 0 and again["faults_recorded"] == 2
    retried = run(RunSpec(**{**s.__dict__, "retry_faults": True}), workers=1, progress=False)
    assert retried["ran"] == 2 and retried["failures"] == 2


def test_a_perturbation_that_cannot_place_its_object_is_that_episodes_fault(tmp_path):
    toml = tmp_path / "c.toml"
    toml.write_text('[conditions.far]\nperturbations = [{name = "translation", max_offset = 0.5, max_redraws = 0}]\n')
    out = run(spec(tmp_path / "runs", ("random",), conditions=("far",), episodes=4, conditions_file=str(toml)),
              progress=False, isolate=False)
    frame = ResultsStore(tmp_path / "runs").read()
    assert out["ran"] == 4 and len(frame) == 4
    placed = frame["failure"] == ""
    assert (~placed).any() and frame.loc[~placed, "failure"].str.contains("scene setup failed").all()


@pytest.mark.parametrize("params, message", [
    ("max_offset = 3.0", "max_offset=3.0 is outside"),
    ("max_redraws = -5", "max_redraws=-5 is outside"),
    ("max_offset = nan", "must be finite"),
    ("max_offset = 'far'", "must be a number"),
])
def test_bad_perturbation_parameters_fail_before_any_episode(tmp_path, params, message):
    toml = tmp_path / "c.toml"
    toml.write_text(f'[conditions.bad]\nperturbations = [{{name = "translation", {params}}}]\n')
    with pytest.raises(SfbenchError, match=message):
        run(spec(tmp_path / "runs", ("random",), conditions=("bad",), conditions_file=str(toml)), progress=False)
    assert not (tmp_path / "runs" / SHORT_TASK).exists()


def test_a_corrupt_record_is_moved_aside_and_rerun(tmp_path, healthy):
    s = spec(tmp_path, ("random",))
    run(s, progress=False, isolate=False)
    victim = sorted(ResultsStore(tmp_path).files())[0]
    victim.write_bytes(b"half a parquet file")
    out = run(s, progress=False, isolate=False)
    assert out["corrupt"] == 1 and out["ran"] == 1
    assert list((tmp_path / ".corrupt").rglob("*.parquet"))
    pd.testing.assert_frame_equal(records(tmp_path), healthy)


def test_a_results_store_that_is_a_file_is_refused_up_front(tmp_path):
    path = tmp_path / "file"
    path.write_text("x")
    with pytest.raises(SfbenchError, match="is a file, not a directory"):
        run(spec(path, ("random",)), progress=False)


def test_cli_exits_3_on_faults_and_tables_count_them(tmp_path):
    from typer.testing import CliRunner

    from robustbench_sf.cli import EXIT_FAULTS, app
    cli = CliRunner()
    args = ["run", "--task", SHORT_TASK, "--profile", "test", "--seeds", "42", "--episodes", "2", "--results",
            str(tmp_path), "--policy", "faulty_policies:AbortingPolicy"]
    res = cli.invoke(app, args)
    assert res.exit_code == EXIT_FAULTS == 3, res.output
    assert "worker killed by SIGABRT" in res.output
    res = cli.invoke(app, args)  # nothing re-run, but the recorded faults still fail the run
    assert res.exit_code == 3 and "2 more recorded before" in res.output, res.output
    for fmt, mark in (("md", "0 f=2"), ("latex", "$^{f2}$"), ("csv", ",2,2"), ("json", '"faults": 2')):
        res = cli.invoke(app, ["table", "--task", SHORT_TASK, "--results", str(tmp_path), "--format", fmt])
        assert res.exit_code == 0 and mark in res.output, res.output
    # --until-decided names a pkg.mod:Class by the name its records take, and its faults fail the run too
    res = cli.invoke(app, args + ["--policy", "random", "--until-decided", "aborting:random"])
    assert res.exit_code == 3 and "fault aborting/level0: worker killed by SIGABRT" in res.output, res.output


@pytest.mark.parametrize("bad, reason, limits", [
    ("faulty_policies:PoisonedAbortingPolicy", "worker killed by SIGABRT", {}),
    ("faulty_policies:PoisonedHangingPolicy", "timed out after 25 s", {"episode_timeout": 25}),  # a healthy
    # episode beside it runs alone within the limit too: 10 s was exceeded on a loaded 2-core machine
])
def test_at_the_default_batch_only_the_bad_episodes_fault_and_within_the_limit(tmp_path, bad, reason, limits):
    """A crash or hang in a batched call takes its whole lockstep block down; the block's episodes
    are then run alone, so only the episodes that fault alone are recorded as faults, and the others
    are the records they would have been (the same as the random policy's: same noise stream)."""
    import time

    import numpy as np
    from faulty_policies import poisoned

    from robustbench_sf.rollout.seeding import EpisodeStreams

    seed, eps = 43, 2  # one poisoned episode (1) beside a healthy one: each limit is waited out once
    bad_eps = {i for i in range(eps) if poisoned(EpisodeStreams(seed, SHORT_TASK, "level0", i).policy())}
    assert 0 < len(bad_eps) < eps
    t0 = time.perf_counter()
    out = run(spec(tmp_path, (bad,), seeds=(seed,), episodes=eps, batch=10, **limits), workers=1, progress=False)
    elapsed = time.perf_counter() - t0
    assert out["ran"] == eps and out["failures"] == len(bad_eps)
    rows = ResultsStore(tmp_path).read().sort_values("episode").reset_index(drop=True)
    faulted = set(rows[rows["failure"] != ""]["episode"])
    assert faulted == bad_eps and rows[rows["failure"] != ""]["failure"].str.contains(reason).all()
    healthy = tmp_path / "healthy"
    run(spec(healthy, ("random",), seeds=(seed,), episodes=eps, batch=10), progress=False, isolate=False)
    ref = ResultsStore(healthy).read().sort_values("episode").reset_index(drop=True)
    ok = ~rows["episode"].isin(bad_eps)
    assert np.array_equal(rows[ok]["actions_digest"], ref[ok]["actions_digest"])
    if "episode_timeout" in limits:  # the block, then each bad episode alone: one limit each
        assert elapsed < limits["episode_timeout"] * (1 + len(bad_eps)) + 120


@pytest.mark.parametrize("sig", ["SIGKILL", "SIGTERM"])
def test_workers_and_a_hanging_policy_die_with_their_parent(tmp_path, sig):
    import os
    import signal
    import subprocess
    import sys
    import time

    import psutil

    cmd = [sys.executable, "-m", "robustbench_sf.cli", "run", "--task", SHORT_TASK, "--policy",
           "faulty_policies:HangingPolicy", "--seeds", "42", "--episodes", "1", "--profile", "test",
           "--results", str(tmp_path)]
    mark = tmp_path / "hanging"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([os.path.dirname(__file__), os.getcwd()]),
           "SFBENCH_TEST_HANG_MARK": str(mark)}
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    parent = psutil.Process(proc.pid)
    deadline = time.time() + 180
    while time.time() < deadline and not mark.exists():
        time.sleep(0.2)
    assert mark.exists(), "the worker never reached the hanging act()"
    workers = parent.children(recursive=True)
    proc.send_signal(getattr(signal, sig))
    proc.wait(timeout=60)
    gone, alive = psutil.wait_procs(workers, timeout=30)
    assert not alive, [p.pid for p in alive]


POOL_SCRIPT = """
import os, time
from concurrent.futures import ProcessPoolExecutor
from robustbench_sf.util.processes import worker_context, worker_started
if __name__ == "__main__":
    with ProcessPoolExecutor(1, mp_context=worker_context(), initializer=worker_started,
                             initargs=(dict(os.environ), os.getpid())) as pool:
        print(pool.submit(os.getpid).result(), flush=True)
        pool.submit(time.sleep, 120).result()
"""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_pools_workers_die_with_the_command_that_started_them(tmp_path, sig):
    """`sfbench reproduce --train-jobs N` and the demo recorders run jobs in a process pool: a
    SIGTERM or kill -9 of the command ends its workers too (they once trained on, orphaned)."""
    script = tmp_path / "pool.py"
    script.write_text(POOL_SCRIPT)
    parent = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    worker = int(parent.stdout.readline())
    parent.send_signal(sig)
    parent.wait(timeout=30)
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline:
        try:
            os.kill(worker, 0)
        except ProcessLookupError:
            return
        time.sleep(0.2)
    os.kill(worker, signal.SIGKILL)  # ours: stop it before failing
    pytest.fail(f"the pool's worker {worker} outlived its parent by 15 s")
