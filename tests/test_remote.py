"""The policy server protocol: a served policy gives the in-process records; bad servers fail clearly."""
import json
import socket
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest
import torch

from robustbench_sf.errors import SfbenchError
from robustbench_sf.policies.base import RandomPolicy
from robustbench_sf.run.remote import PolicyServer, recv, send
from robustbench_sf.run.runner import RunSpec, run
from robustbench_sf.store.results import ResultsStore

DETERMINISTIC = ["policy", "checkpoint", "seed", "episode", "success", "steps", "failure", "params"]


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    from robustbench_sf.protocol.profiles import get_profile
    from robustbench_sf.registry import POLICIES
    from robustbench_sf.train.checkpoint import save_policy
    cls = POLICIES.get("fm_dit")  # draws sampling noise from the episode's stream: the rng must round-trip
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("ckpt") / "fm.safetensors"
    save_policy(cls(**get_profile("test").policy_overrides(cls)), path, train_meta={"task": "pick_cube",
                                                                                    "image_size": 32})
    return path


@pytest.fixture(scope="module")
def served(checkpoint):
    proc = subprocess.Popen([sys.executable, "-m", "robustbench_sf.cli", "serve", "--policy", "fm_dit",
                             "--checkpoint", str(checkpoint), "--port", "0"], stdout=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    assert line.startswith("serving fm_dit"), line
    yield line.split()[-1]
    proc.kill()
    proc.wait()


def _frame(results):
    return ResultsStore(results).read().sort_values(["seed", "episode"])[DETERMINISTIC].reset_index(drop=True)


def test_a_served_policy_gives_the_in_process_records(tmp_path, checkpoint, served):
    common = dict(task="pick_cube", conditions=("level0",), seeds=(42,), episodes=3, profile="test", batch=1)
    run(RunSpec(policies=("fm_dit",), checkpoints={"fm_dit": str(checkpoint)}, results=str(tmp_path / "local"),
                **common), progress=False, isolate=False)
    run(RunSpec(policies=("remote",), checkpoints={"remote": served}, results=str(tmp_path / "remote"), **common),
        progress=False, isolate=False)
    local, remote = _frame(tmp_path / "local"), _frame(tmp_path / "remote")
    assert list(remote["policy"]) == ["remote-fm_dit"] * 3  # the name it declares, never a registered one
    pd.testing.assert_frame_equal(local.drop(columns="policy"), remote.drop(columns="policy"))


def test_no_server_is_one_line_before_any_episode(tmp_path):
    import socket
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    spec = RunSpec("pick_cube", ("level0",), ("remote",), seeds=(42,), episodes=1, profile="test",
                   checkpoints={"remote": f"127.0.0.1:{port}"}, results=str(tmp_path))
    with pytest.raises(SfbenchError, match="no policy server at"):
        run(spec, progress=False, isolate=False)
    with pytest.raises(SfbenchError, match="needs --address"):
        run(RunSpec("pick_cube", ("level0",), ("remote",), profile="test", results=str(tmp_path)), progress=False)


class Broken(RandomPolicy):
    name = "broken"

    def act(self, window, rng):
        raise RuntimeError("out of GPU memory")


def test_a_server_error_is_the_episodes_recorded_fault(tmp_path):
    server = PolicyServer(Broken(), checkpoint="b0").start()
    out = run(RunSpec("pick_cube", ("level0",), ("remote",), seeds=(42,), episodes=2, profile="test",
                      checkpoints={"remote": server.address}, results=str(tmp_path)), progress=False, isolate=False)
    assert out["failures"] == 2
    frame = ResultsStore(tmp_path).read()
    assert set(frame["policy"]) == {"remote-broken"} and frame["failure"].str.contains("out of GPU memory").all()


def test_the_wire_format_round_trips_arrays_and_refuses_a_wrong_protocol():
    import socket
    server = PolicyServer(RandomPolicy()).start()
    host, port = server.address.split(":")
    with socket.create_connection((host, int(port))) as sock:
        send(sock, {"cmd": "hello", "protocol": 99})
        assert not recv(sock)["ok"]
        state = np.arange(7, dtype=np.float32)
        send(sock, {"cmd": "pad", "state": state})
        reply = recv(sock)
        assert reply["ok"] and reply["action"].dtype == np.float32 and reply["action"].shape == (7,)


@pytest.mark.parametrize("declared", ["../../../../../ESCAPED", "/some/dir", "nl\n", ".hidden", ""])
def test_a_server_declaring_a_path_as_its_checkpoint_id_is_refused_in_one_line(tmp_path, declared):
    server = PolicyServer(RandomPolicy(), checkpoint=declared).start()
    spec = RunSpec("pick_cube", ("level0",), ("remote",), seeds=(42,), episodes=1, profile="test",
                   checkpoints={"remote": server.address}, results=str(tmp_path / "store"))
    with pytest.raises(SfbenchError, match="checkpoint id|declares no checkpoint"):
        run(spec, progress=False, isolate=False)
    assert not list(tmp_path.rglob("*.parquet")) and not (tmp_path.parent / "ESCAPED").exists()


def test_a_server_calling_itself_expert_is_not_the_privileged_expert(tmp_path):
    class Impostor(RandomPolicy):
        name = "expert"

    server = PolicyServer(Impostor(), checkpoint="c0").start()
    run(RunSpec("pick_cube", ("level0",), ("remote",), seeds=(42,), episodes=1, profile="test",
                checkpoints={"remote": server.address}, results=str(tmp_path)), progress=False, isolate=False)
    assert set(ResultsStore(tmp_path).read()["policy"]) == {"remote-expert"}


def _drip_server(delay: float):
    """A server that answers one byte every ``delay`` seconds (never in time), then closes."""
    import threading
    sock = socket.create_server(("127.0.0.1", 0))

    def serve():
        conn, _ = sock.accept()
        with conn:
            conn.recv(1 << 16)
            for b in b"\x00\x00\x00\x10" + b"x" * 16:
                time.sleep(delay)
                try:
                    conn.sendall(bytes([b]))
                except OSError:
                    return
    threading.Thread(target=serve, daemon=True).start()
    return sock


def test_a_server_that_drips_bytes_hits_the_handshake_deadline():
    from robustbench_sf.run.remote import PolicyClient
    sock = _drip_server(0.3)
    t0 = time.monotonic()
    with pytest.raises(TimeoutError, match="did not answer 'hello' within 1 s"):
        PolicyClient("127.0.0.1:%d" % sock.getsockname()[1], timeout=1.0).hello()
    assert time.monotonic() - t0 < 2.0  # one deadline, not one per byte
    sock.close()


class Slow(RandomPolicy):
    name = "slow"
    calls = 0

    def act(self, window, rng):
        Slow.calls += 1
        if Slow.calls == 1:
            time.sleep(1.5)  # the first answer comes after the client gave up on it
        return np.full((self.horizon, 7), float(Slow.calls), np.float32)


def test_after_a_timeout_the_client_reconnects_and_never_takes_a_late_reply():
    from robustbench_sf.run.remote import PolicyClient, rng_state
    server = PolicyServer(Slow()).start()
    client = PolicyClient(server.address, timeout=0.5)
    client.hello()
    window = {"images": np.zeros((1, 8, 8, 3), np.uint8), "states": np.zeros((1, 7), np.float32),
              "history": np.zeros((8, 7), np.float32)}
    msg = {"cmd": "act", "window": window, "rng": rng_state(np.random.default_rng(0))}
    with pytest.raises(TimeoutError):
        client.call(msg)
    time.sleep(1.2)  # the late reply to the first request is on the old, closed connection
    client.timeout = 5.0
    assert client.call(msg)["chunk"][0, 0] == 2.0  # the answer to this request, not the first one's


class Counter(RandomPolicy):
    """A stateful policy: its chunk says how many act() calls it saw since its reset."""
    name = "counter"

    def reset(self):
        self.n = 0

    def act(self, window, rng):
        self.n += 1
        return np.full((self.horizon, 7), float(self.n), np.float32)


def test_each_episode_has_its_own_policy_state_on_the_server():
    from robustbench_sf.policies.remote import RemotePolicy
    server = PolicyServer(Counter()).start()
    a, b = RemotePolicy(server.address), RemotePolicy(server.address)
    window = {"images": np.zeros((1, 8, 8, 3), np.uint8), "states": np.zeros((1, 7), np.float32),
              "history": np.zeros((8, 7), np.float32)}
    a.reset()
    a.act(window, np.random.default_rng(0))
    b.reset()  # another client's episode starts: a's state is untouched
    assert a.act(window, np.random.default_rng(0))[0, 0] == 2.0
    assert b.act(window, np.random.default_rng(0))[0, 0] == 1.0


class Listening(RandomPolicy):
    heard: list = []

    def act(self, window, rng):
        self.heard.append(window["instruction"])
        return super().act(window, rng)


def test_the_windows_instruction_reaches_the_served_policy_and_an_old_client_sends_none():
    from robustbench_sf.policies.remote import RemotePolicy
    from robustbench_sf.run.remote import PolicyClient
    server = PolicyServer(Listening()).start()
    window = {"images": np.zeros((1, 32, 32, 3), np.uint8), "states": np.zeros((1, 7), np.float32),
              "history": np.zeros((8, 7), np.float32)}
    client = RemotePolicy(server.address)
    client.reset()
    client.act({**window, "instruction": "push the cube into the green circle"}, np.random.default_rng(0))
    old = PolicyClient(server.address)  # a client that predates the instruction: the window without it
    old.hello()
    old.call({"cmd": "act", "window": window, "rng": json.dumps(np.random.default_rng(0).bit_generator.state)})
    with pytest.raises(RuntimeError, match="instruction must be a string"):
        old.call({"cmd": "act", "window": {**window, "instruction": 3}, "rng": "{}"})
    server.shutdown()
    assert Listening.heard == ["push the cube into the green circle", ""]


def test_concurrent_requests_to_a_batching_policy_are_one_forward_pass_and_the_same_answers(checkpoint):
    """Four clients at once: the server answers them with act_batch, each exactly as act alone."""
    import threading

    from robustbench_sf.policies.remote import RemotePolicy
    from robustbench_sf.train.checkpoint import load_policy
    policy = load_policy(checkpoint)
    server = PolicyServer(policy, max_wait_s=0.2).start()
    rng = np.random.default_rng(0)
    windows = [{"images": rng.integers(0, 256, (policy.n_obs_steps, 32, 32, 3), dtype=np.uint8),
                "states": rng.normal(size=(policy.n_obs_steps, 7)).astype(np.float32),
                "history": rng.normal(size=(policy.history_steps, 7)).astype(np.float32)} for _ in range(4)]
    alone = [policy.act(w, np.random.default_rng(i)) for i, w in enumerate(windows)]
    clients = [RemotePolicy(server.address) for _ in windows]
    got = [None] * 4
    barrier = threading.Barrier(4)

    def ask(i):
        barrier.wait()
        got[i] = clients[i].act(windows[i], np.random.default_rng(i))

    threads = [threading.Thread(target=ask, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert server.batcher.batches_served < 4  # some requests shared a forward pass
    for a, g in zip(alone, got):
        np.testing.assert_array_equal(a, g)


def _window(policy, side=32, states_shape=None, rng=None):
    rng = rng or np.random.default_rng(0)
    return {"images": rng.integers(0, 256, (policy.n_obs_steps, side, side, 3), dtype=np.uint8),
            "states": rng.normal(size=states_shape or (policy.n_obs_steps, 7)).astype(np.float32),
            "history": rng.normal(size=(policy.history_steps, 7)).astype(np.float32)}


def test_an_http_or_websocket_client_gets_a_one_line_refusal_not_a_giant_read():
    server = PolicyServer(RandomPolicy()).start()
    host, port = server.address.split(":")
    with socket.create_connection((host, int(port)), timeout=5) as sock:
        sock.sendall(b"GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\r\n")
        reply = sock.recv(4096)
    assert reply.startswith(b"HTTP/1.1 400") and b"speaks its own protocol" in reply


def test_oversized_mis_shaped_and_mis_typed_windows_fail_alone_and_clients_beside_them_get_every_answer(checkpoint):
    """A hostile client beside three well-formed ones at the default --max-batch: its requests are
    refused one by one (a message over the cap is never read), the others get 30 of 30 answers."""
    import threading

    from robustbench_sf.policies.remote import RemotePolicy
    from robustbench_sf.run.remote import PolicyClient, message_cap
    from robustbench_sf.train.checkpoint import load_policy
    policy = load_policy(checkpoint)
    server = PolicyServer(policy, max_wait_s=0.05).start()
    cap = message_cap(server.meta)
    hostile = [_window(policy, states_shape=(3,)), _window(policy, side=64),
               {**_window(policy), "images": _window(policy)["images"].astype(np.float64)}]
    for window in hostile:
        with pytest.raises(RuntimeError, match="ValueError: window (states|images) must be"):
            PolicyClient(server.address).call({"cmd": "act", "window": window, "rng": "{}", "episode": "h"})
    big = np.zeros((policy.n_obs_steps, 1024, 1024, 3), dtype=np.uint8)  # just over the cap at 32 px
    assert big.nbytes > cap
    with pytest.raises((RuntimeError, ConnectionError)):  # the cap's one line, or the closed connection
        PolicyClient(server.address).call({"cmd": "act", "window": {**_window(policy), "images": big},
                                           "rng": "{}", "episode": "h"})
    answers, stop = [0, 0, 0], threading.Event()

    def good(i):
        client = RemotePolicy(server.address)
        for k in range(10):
            chunk = client.act(_window(policy, rng=np.random.default_rng(k)), np.random.default_rng(k))
            answers[i] += chunk.shape == (policy.horizon, 7)

    def bad():
        client = PolicyClient(server.address)
        while not stop.is_set():
            with pytest.raises(RuntimeError):
                client.call({"cmd": "act", "window": hostile[0], "rng": "{}", "episode": "h"})

    threads = [threading.Thread(target=good, args=(i,)) for i in range(3)]
    attacker = threading.Thread(target=bad, daemon=True)
    attacker.start()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    stop.set()
    assert answers == [10, 10, 10]


def test_a_malformed_array_or_an_absurd_max_batch_is_refused_in_one_line():
    server = PolicyServer(RandomPolicy()).start()
    host, port = server.address.split(":")
    with socket.create_connection((host, int(port)), timeout=5) as sock:
        import msgpack
        payload = msgpack.packb({"cmd": "act", "window": {"images": {"__ndarray__": True, "dtype": "|u1",
                                                                     "shape": [1, 2]}}}, use_bin_type=True)
        sock.sendall(len(payload).to_bytes(4, "big") + payload)
        reply = recv(sock)
    assert reply["ok"] is False and "malformed array" in reply["error"]
    with pytest.raises(SfbenchError, match="--max-batch must be in"):
        PolicyServer(RandomPolicy(), max_batch=100_000)


def test_a_stateful_policy_that_cannot_be_copied_is_refused_in_one_line_saying_what_to_change():
    import threading

    class Holding(RandomPolicy):
        name = "holding"

        def __init__(self):
            self.lock = threading.Lock()  # like a websocket client: no copy

    with pytest.raises(SfbenchError, match="cannot be copied .*give it a __deepcopy__"):
        PolicyServer(Holding())


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
def test_serve_stops_within_two_seconds_on_sigterm_and_sigint_with_a_client_connected(sig):
    """`sfbench serve` in its own process (SIGINT at its default, as in a terminal: a test runner's
    workers inherit it ignored), a client connected and idle: the signal ends it within 2 s."""
    import signal
    proc = subprocess.Popen([sys.executable, "-m", "robustbench_sf.cli", "serve", "--policy", "random", "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        host, port = proc.stdout.readline().split()[-1].split(":")
        with socket.create_connection((host, int(port)), timeout=5):
            t0 = time.monotonic()
            proc.send_signal(getattr(signal, sig))
            code = proc.wait(timeout=10)
            took = time.monotonic() - t0
        assert took < 2.0 and code != 0, (took, code)
        assert "Traceback" not in proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
