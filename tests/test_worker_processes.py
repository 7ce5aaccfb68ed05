"""Workers forked from the fork server behave as spawned ones did: each sees the parent's
environment as it is when the worker starts (not as it was when the fork server started), and a
worker replaced after a crash is a fresh process."""
import os

from robustbench_sf.run.workers import Fault, SupervisedPool


def environment_value(name: str) -> tuple[int, str | None]:
    """(this worker's pid, the value of environment variable ``name`` here)."""
    return os.getpid(), os.environ.get(name)


def crash_or_pid(crash: bool) -> int:
    if crash:
        os.abort()
    return os.getpid()


def _results(pool, items):
    return [result for _, result in sorted(pool.imap_unordered(items))]


def test_a_worker_sees_the_environment_of_its_parent_when_it_starts(monkeypatch):
    monkeypatch.setenv("SFBENCH_TEST_WORKER_ENV", "first")
    pool = SupervisedPool(environment_value, workers=1)
    (pid_a, first), = _results(pool, [("SFBENCH_TEST_WORKER_ENV",)])
    monkeypatch.setenv("SFBENCH_TEST_WORKER_ENV", "second")  # the fork server is running by now
    monkeypatch.setenv("SFBENCH_TEST_WORKER_NEW", "new")
    (pid_b, second), (_, new) = _results(SupervisedPool(environment_value, workers=1),
                                         [("SFBENCH_TEST_WORKER_ENV",), ("SFBENCH_TEST_WORKER_NEW",)])
    assert (first, second, new) == ("first", "second", "new")
    assert pid_a != pid_b != os.getpid()
    monkeypatch.delenv("SFBENCH_TEST_WORKER_NEW")
    (_, gone), = _results(SupervisedPool(environment_value, workers=1), [("SFBENCH_TEST_WORKER_NEW",)])
    assert gone is None


def test_a_crashed_worker_is_replaced_by_a_fresh_process():
    pool = SupervisedPool(crash_or_pid, workers=1)
    before, crashed, after = _results(pool, [(False,), (True,), (False,)])
    assert isinstance(crashed, Fault) and "SIGABRT" in crashed.reason
    assert before != after and pool.replaced == 1
