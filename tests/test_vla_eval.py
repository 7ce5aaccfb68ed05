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

    from robustbench_sf.policies.vla_eval import VlaEvalPolicy
    absolute = VlaEvalPolicy.handshake(address)["checkpoint"]
    assert absolute == records["checkpoint"].iloc[0]
    assert absolute.endswith(":server-noise")  # a foreign server's noise is its own: the records say so
    server_id = absolute.removesuffix(":server-noise")
    assert VlaEvalPolicy.handshake(address + "?actions=delta")["checkpoint"] == server_id + ":delta:server-noise"
    with pytest.raises(ValueError, match="valid mappings are absolute, delta"):
        VlaEvalPolicy.handshake(address + "?actions=velocity")
    from short_tasks import SHORT_TASK
    delta = RunSpec(SHORT_TASK, ("level0",), ("vla-eval",), (42,), 1, "test", results=str(tmp_path / "delta"),
                    checkpoints={"vla-eval": address + "?actions=delta"}, batch=1)
    assert not run(delta, workers=1, progress=False, isolate=False).get("faults")
    assert list(ResultsStore(tmp_path / "delta").read()["checkpoint"]) == [server_id + ":delta:server-noise"]


BENCHMARK = "robustbench_sf.run.vla_eval_benchmark:SfbenchBenchmark"


def test_vla_evals_own_orchestrator_drives_sfbench_scenes_as_a_benchmark(tmp_path, vla_eval_server):
    """vla-eval's orchestrator runs sfbench's conditions against vla-eval's server; the benchmark's
    records meet `sfbench run`'s on the same keys: the same scenes, the same perturbation draws
    (a mid-rollout displacement's included), so the two pair like any two sfbench runs."""
    import asyncio

    from short_tasks import SOLVABLE_TASK
    from vla_eval.orchestrator import Orchestrator

    address, seen = vla_eval_server
    conditions = ["level0", "noise_8", "displace_10cm"]
    config = {"server": {"url": address}, "render": "cpu", "output_dir": str(tmp_path / "vla_eval_out"),
              "benchmarks": [{"benchmark": BENCHMARK, "episodes_per_task": 1,
                              "params": {"task": SOLVABLE_TASK, "conditions": conditions, "seeds": [42],
                                         "profile": "test", "results": str(tmp_path / "runs"),
                                         "policy": "hold_still"}}]}
    summaries = asyncio.run(Orchestrator(config, no_save=True).run())
    assert summaries and not summaries[0].get("partial"), summaries
    ours = ResultsStore(tmp_path / "runs").read().set_index(["condition", "seed", "episode"]).sort_index()
    assert len(ours) == 3 and set(ours["policy"]) == {"hold_still"} and not ours["failure"].any()
    lines = [json.loads(x) for x in seen.read_text().splitlines()]
    assert len(lines) == int(ours["steps"].sum())  # every control step was one vla-eval round trip
    from robustbench_sf.api import task_instruction
    from robustbench_sf.protocol.profiles import get_profile
    from robustbench_sf.registry import TASKS
    size = get_profile("test").image_size
    assert {x["task"] for x in lines} == {task_instruction(TASKS.get(SOLVABLE_TASK))}  # the task's instruction
    assert {tuple(x["image"][0]) for x in lines} == {(size, size, 3)}  # the profile's image size

    spec = RunSpec(SOLVABLE_TASK, tuple(conditions), ("expert",), (42,), 1, "test",
                   results=str(tmp_path / "sfbench_runs"), batch=1)
    assert not run(spec, workers=1, progress=False, isolate=False).get("faults")
    theirs = ResultsStore(tmp_path / "sfbench_runs").read().set_index(["condition", "seed", "episode"]).sort_index()
    assert list(ours.index) == list(theirs.index)
    assert (ours["definition"] == theirs["definition"]).all()
    assert (ours["scene_fingerprint"] == theirs["scene_fingerprint"]).all()
    displaced = ours.loc["displace_10cm", "params"].map(json.loads)
    assert all(p["displacement"].get("steps") for p in displaced)  # the displacement fired in every episode
    assert (ours["params"] == theirs["params"]).all()


def test_the_vla_eval_benchmark_refuses_what_it_cannot_run_in_one_line():
    from robustbench_sf.errors import SfbenchError
    from robustbench_sf.run.vla_eval_benchmark import SfbenchBenchmark

    with pytest.raises(SfbenchError, match="mode: live"):
        SfbenchBenchmark(task="pick_cube", conditions=["delay_1"], profile="test")
    with pytest.raises(SfbenchError, match="policy: NAME"):
        SfbenchBenchmark(task="pick_cube", profile="test", results="somewhere")
    with pytest.raises(SfbenchError, match="unknown condition"):
        SfbenchBenchmark(task="pick_cube", conditions=["level9"], profile="test")


@pytest.fixture(scope="module")
def fm_dit_checkpoint(tmp_path_factory):
    from conftest import untrained_fm_dit
    from short_tasks import SHORT_TASK
    return untrained_fm_dit(tmp_path_factory.mktemp("ckpt"), SHORT_TASK)


def test_an_sfbench_policy_served_over_vla_eval_gives_the_in_process_records(tmp_path, fm_dit_checkpoint):
    """`sfbench serve --wire vla-eval`, driven by vla-eval's orchestrator on sfbench's benchmark, and
    by sfbench's `--policy vla-eval` client, gives the records `sfbench run` gives in-process: every
    executed action the same, noise included."""
    import asyncio

    from short_tasks import SHORT_TASK
    from vla_eval.orchestrator import Orchestrator

    proc = subprocess.Popen([sys.executable, "-m", "robustbench_sf.cli", "serve", "--wire", "vla-eval", "--policy",
                             "fm_dit", "--checkpoint", str(fm_dit_checkpoint), "--port", "0"],
                            stdout=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("serving fm_dit") and line.rstrip().endswith("(vla-eval wire)"), line
        address = line.split()[-3]
        conditions = ["level0", "noise_8"]
        config = {"server": {"url": address}, "render": "cpu", "output_dir": str(tmp_path / "vla_eval_out"),
                  "benchmarks": [{"benchmark": BENCHMARK, "episodes_per_task": 1,
                                  "params": {"task": SHORT_TASK, "conditions": conditions, "seeds": [42],
                                             "profile": "test", "results": str(tmp_path / "served")}}]}
        summaries = asyncio.run(Orchestrator(config, no_save=True).run())
        assert summaries and not summaries[0].get("partial"), summaries
        client = RunSpec(SHORT_TASK, tuple(conditions), ("vla-eval",), (42,), 1, "test", batch=1,
                         checkpoints={"vla-eval": address}, results=str(tmp_path / "client"))
        assert not run(client, workers=1, progress=False, isolate=False).get("faults")
    finally:
        proc.kill()
        proc.wait()
    spec = RunSpec(SHORT_TASK, tuple(conditions), ("fm_dit",), (42,), 1, "test",
                   checkpoints={"fm_dit": str(fm_dit_checkpoint)}, results=str(tmp_path / "local"), batch=1)
    assert not run(spec, workers=1, progress=False, isolate=False).get("faults")
    cols = ["task", "condition", "definition", "policy", "checkpoint", "seed", "episode", "success", "steps",
            "params", "scene_fingerprint", "actions_digest"]
    served = ResultsStore(tmp_path / "served").read().sort_values(["condition", "episode"])[cols]
    local = ResultsStore(tmp_path / "local").read().sort_values(["condition", "episode"])[cols]
    assert len(served) == 2 and not served["checkpoint"].eq("vla-eval-benchmark").any()  # the server's own id
    assert served.reset_index(drop=True).equals(local.reset_index(drop=True))
    same = ["condition", "definition", "seed", "episode", "success", "steps", "params", "scene_fingerprint",
            "actions_digest"]  # the client keys its records by the server's HELLO, not the policy's name
    by_client = ResultsStore(tmp_path / "client").read().sort_values(["condition", "episode"])
    assert not by_client["checkpoint"].str.endswith(":server-noise").any()  # keyed: the episode's own stream
    assert by_client[same].reset_index(drop=True).equals(local[same].reset_index(drop=True))
