"""``--policy vla-eval``: sfbench evaluates a policy behind a vla-eval model server built from
vla-eval's own package (``PredictModelServer`` + ``serve``, run in its own process)."""
import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("vla_eval", reason="vla-eval is a test extra (pip install -e .[test])")

from robustbench_sf.run.runner import RunSpec, run  # noqa: E402
from robustbench_sf.store.results import ResultsStore  # noqa: E402

HERE = Path(__file__).resolve().parent


def start_vla_eval_server(log: Path) -> tuple[subprocess.Popen, str]:
    """vla-eval's server in a process of its own (stopped by pid by the caller); its address."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen([sys.executable, str(HERE / "vla_eval_echo.py"), str(port), str(log)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            return proc, f"ws://127.0.0.1:{port}"
        except OSError:
            if proc.poll() is not None:
                raise RuntimeError(proc.stderr.read().decode())
            time.sleep(0.2)
    proc.kill()
    raise RuntimeError("vla-eval's server did not start in 60 s")


@pytest.fixture
def vla_eval_server(tmp_path):
    proc, address = start_vla_eval_server(tmp_path / "seen.jsonl")
    yield address, tmp_path / "seen.jsonl"
    proc.kill()
    proc.wait()


def test_policy_vla_eval_evaluates_a_vla_eval_model_server(tmp_path, vla_eval_server):
    address, seen = vla_eval_server
    spec = RunSpec("pick_cube", ("level0",), ("vla-eval",), (42,), 2, "test", checkpoints={"vla-eval": address},
                   results=str(tmp_path / "runs"), batch=1)
    result = run(spec, workers=1, progress=False, isolate=False)
    assert not result.get("faults"), result
    records = ResultsStore(tmp_path / "runs").read()
    assert list(records["policy"]) == ["remote-vla-eval"] * 2  # the server's name, never a registered one
    assert records["checkpoint"].str.startswith("vla-eval-").all() and records["checkpoint"].nunique() == 1
    lines = [json.loads(x) for x in seen.read_text().splitlines()]
    assert len(lines) == int(records["steps"].sum())  # one observation per control step, each answered
    assert {tuple(x["image"][0]) for x in lines} == {(32, 32, 3)} and {x["image"][1] for x in lines} == {"uint8"}
    assert {tuple(x["state"]) for x in lines} == {(7,)}
    assert [x["step"] for x in lines][:3] == [0, 1, 2]  # a new episode starts the server's step count again
