"""Concurrent runs on one results store split the work through episode claims
(robustbench_sf.store.claims); stale claims (dead process, expired) are taken over."""
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from short_tasks import SHORT_TASK

from robustbench_sf.run.runner import RunSpec, plan, run
from robustbench_sf.store.claims import HOST, Claims
from robustbench_sf.store.results import ResultsStore

TESTS = Path(__file__).parent
DETERMINISTIC = ["condition", "policy", "seed", "episode", "success", "steps", "failure", "params"]
SEEDS, EPISODES = "42,43", 3


def records(root):
    frame = ResultsStore(root).read()
    return frame.sort_values(["seed", "episode"])[DETERMINISTIC].reset_index(drop=True)


def cli_run(results: Path, summary: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")]),
           "SFBENCH_TEST_SLOW_S": "0.2"}  # 1 s a 40-step episode: the two runs overlap
    return subprocess.Popen(
        [sys.executable, "-m", "robustbench_sf", "run", "--task", SHORT_TASK, "--profile", "test",
         "--policy", "faulty_policies:SlowPolicy", "--seeds", SEEDS, "--episodes", str(EPISODES),
         "--results", str(results), "--json", str(summary), "--batch", "1"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def test_two_concurrent_runs_split_the_episodes_and_record_what_one_run_would(tmp_path, monkeypatch):
    alone = tmp_path / "alone"
    monkeypatch.setenv("SFBENCH_TEST_SLOW_S", "0")  # alone, in this process: no need to be slow
    run(RunSpec(SHORT_TASK, ("level0",), ("faulty_policies:SlowPolicy",), (42, 43), EPISODES, "test",
                results=str(alone), batch=1), progress=False, isolate=False)
    shared = tmp_path / "shared"
    procs = [cli_run(shared, tmp_path / f"summary{i}.json") for i in range(2)]
    outs = [p.communicate(timeout=600)[0] for p in procs]
    assert all(p.returncode == 0 for p in procs), outs
    ran = [int(out.split(" episodes run")[0].split()[-1]) for out in outs]
    assert sum(ran) == 2 * EPISODES, outs  # no episode ran twice
    assert min(ran) >= 1, outs  # both runs did part of the work
    pd.testing.assert_frame_equal(records(shared), records(alone))
    assert not list(shared.rglob("*.claim")), "claims are released once their records are written"


def keys(tmp_path):
    spec = RunSpec("pick_cube", ("level0",), ("random",), (42,), 2, "test", results=str(tmp_path))
    return [job.key("pick_cube") for job in plan(spec)]


def write_claim(claims, key, **owner):
    path = claims.path(key)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"pid": os.getpid(), "host": HOST, "created": None, "time": time.time(), **owner}))
    return path


def test_a_live_claim_is_respected_and_all_or_none_are_taken(tmp_path):
    store = ResultsStore(tmp_path)
    a, b = keys(tmp_path)
    write_claim(Claims(store), b)  # held by this (live) process, as another run would
    mine = Claims(store)
    assert not mine.acquire(b)
    assert not mine.acquire_all([a, b]) and not mine.path(a).exists()  # a was released again
    assert mine.acquire(a) and mine.path(a).exists()
    mine.release_all()
    assert not mine.path(a).exists() and Claims(store).path(b).exists()  # never removes others' claims


def test_claims_of_dead_processes_and_expired_claims_are_taken_over(tmp_path):
    store = ResultsStore(tmp_path)
    a, b = keys(tmp_path)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    write_claim(Claims(store), a, pid=int(dead.stdout))
    far = write_claim(Claims(store), b, host="another-machine")
    mine = Claims(store, stale_s=3600)
    assert mine.acquire(a), "the claim's process is gone"
    assert not mine.acquire(b), "another host's fresh claim holds"
    old = time.time() - 7200
    os.utime(far, (old, old))
    assert mine.acquire(b), "an expired claim is taken over"
    assert json.loads(mine.path(b).read_text())["pid"] == os.getpid()


@pytest.mark.parametrize("text", ["[1, 2]", '"just a string"', '{"pid": "abc", "host": "me"}', '{"pid": -5}',
                                  '{"pid": 1, "created": "yesterday"}', "{" * 5000, "not json"])
def test_a_claim_file_with_odd_json_is_no_claim_once_a_minute_old(tmp_path, text):
    store = ResultsStore(tmp_path)
    a, _ = keys(tmp_path)
    path = Claims(store).path(a)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    mine = Claims(store)
    assert not mine.acquire(a)  # a writer may still be filling it in
    old = time.time() - 120
    os.utime(path, (old, old))
    assert mine.acquire(a)


def test_without_an_episode_timeout_another_hosts_claim_still_expires(tmp_path):
    from robustbench_sf.run.runner import STALE_WITHOUT_TIMEOUT_S
    store = ResultsStore(tmp_path)
    a, _ = keys(tmp_path)
    far = write_claim(Claims(store), a, host="another-machine")
    mine = Claims(store, stale_s=STALE_WITHOUT_TIMEOUT_S)  # what the runner uses at --episode-timeout 0
    assert not mine.acquire(a)
    old = time.time() - STALE_WITHOUT_TIMEOUT_S - 60
    os.utime(far, (old, old))
    assert mine.acquire(a)
