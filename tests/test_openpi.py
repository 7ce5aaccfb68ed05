"""openpi's websocket policy protocol, both ways: openpi-client's own WebsocketClientPolicy against
`sfbench serve --wire openpi`, and `--policy openpi` against a server built as openpi's is (its
msgpack_numpy and the websockets package), with the in-process records where sfbench serves."""
import subprocess
import sys
import threading

import numpy as np
import pandas as pd
import pytest

from robustbench_sf.run.runner import RunSpec, run
from robustbench_sf.store.results import ResultsStore

openpi_client = pytest.importorskip("openpi_client", reason="openpi-client is a test extra (pip install -e .[test])")
pytest.importorskip("websockets")

DETERMINISTIC = ["checkpoint", "seed", "episode", "success", "steps", "failure", "actions_digest"]


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    from conftest import untrained_fm_dit
    return untrained_fm_dit(tmp_path_factory.mktemp("ckpt"))


def test_openpi_clients_own_websocket_policy_drives_sfbench_serve_wire_openpi(checkpoint):
    from openpi_client.websocket_client_policy import WebsocketClientPolicy
    proc = subprocess.Popen([sys.executable, "-m", "robustbench_sf.cli", "serve", "--wire", "openpi", "--policy",
                             "fm_dit", "--checkpoint", str(checkpoint), "--port", "0"], stdout=subprocess.PIPE,
                            text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("serving fm_dit") and "(openpi wire)" in line, line
        client = WebsocketClientPolicy(line.split()[-3])
        assert client.get_server_metadata()["observation"]["image"] == "observation/image"
        for _ in range(3):  # one frame at a time, as openpi clients send them
            out = client.infer({"observation/image": np.zeros((32, 32, 3), np.uint8),
                                "observation/state": np.zeros(7, np.float32), "prompt": "pick up the cube"})
            assert out["actions"].shape == (8, 7) and out["actions"].dtype == np.float32
    finally:
        proc.kill()
        proc.wait()


def _openpi_style_server(horizon: int = 4):
    """A policy server written as openpi's WebsocketPolicyServer is: metadata first, msgpack_numpy,
    one action chunk per observation (here: hold the observed pose, gripper open)."""
    from openpi_client import msgpack_numpy
    from websockets.sync.server import serve

    def handler(ws):
        ws.send(msgpack_numpy.packb({"action_horizon": horizon, "policy": "hold"}))
        for message in ws:
            obs = msgpack_numpy.unpackb(message)
            state = np.asarray(obs["observation/state"], dtype=np.float32)
            action = np.concatenate([state[:6], [-1.0]]).astype(np.float32)
            ws.send(msgpack_numpy.packb({"actions": np.tile(action, (horizon, 1))}))

    server = serve(handler, "127.0.0.1", 0, compression=None, max_size=None)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server, "ws://127.0.0.1:%d" % server.socket.getsockname()[1]


def test_policy_openpi_evaluates_a_server_built_as_openpis_is(tmp_path):
    server, address = _openpi_style_server()
    try:
        out = run(RunSpec("pick_cube", ("level0",), ("openpi",), seeds=(42,), episodes=2, profile="test",
                          checkpoints={"openpi": address}, results=str(tmp_path)), progress=False, isolate=False)
    finally:
        server.shutdown()
    frame = ResultsStore(tmp_path).read()
    assert out["faults_recorded"] == 0 and out["failures"] == 0 and len(frame) == 2
    assert set(frame["policy"]) == {"remote-openpi"} and frame["checkpoint"].iloc[0].startswith("openpi-")
    assert frame["checkpoint"].iloc[0].endswith(":server-noise")  # its noise is its own, and its records say so


def test_an_sfbench_policy_served_over_openpi_gives_the_in_process_records(tmp_path, checkpoint):
    from robustbench_sf.run.openpi_wire import OpenpiServer
    from robustbench_sf.train.checkpoint import file_hash, load_policy
    server = OpenpiServer(load_policy(checkpoint), checkpoint=file_hash(checkpoint)).start()
    common = dict(task="pick_cube", conditions=("level0",), seeds=(42,), episodes=3, profile="test", batch=1)
    run(RunSpec(policies=("fm_dit",), checkpoints={"fm_dit": str(checkpoint)}, results=str(tmp_path / "local"),
                **common), progress=False, isolate=False)
    run(RunSpec(policies=("openpi",), checkpoints={"openpi": server.address}, results=str(tmp_path / "openpi"),
                **common), progress=False, isolate=False)
    server.shutdown()

    def frame(p):
        return ResultsStore(p).read().sort_values(["seed", "episode"])[DETERMINISTIC].reset_index(drop=True)
    pd.testing.assert_frame_equal(frame(tmp_path / "local"), frame(tmp_path / "openpi"))


def test_serve_wire_openpi_hands_the_clients_prompt_to_the_policy():
    """The openpi client's ``prompt`` reaches the served policy as ``window["instruction"]``."""
    from openpi_client.websocket_client_policy import WebsocketClientPolicy

    from robustbench_sf.policies.base import RandomPolicy
    from robustbench_sf.run.openpi_wire import OpenpiServer

    class Listening(RandomPolicy):
        heard: list = []

        def act(self, window, rng):
            self.heard.append(window["instruction"])
            return super().act(window, rng)

    policy = Listening()
    server = OpenpiServer(policy, instruction="the server's own").start()
    try:
        client = WebsocketClientPolicy(server.address)
        obs = {"observation/image": np.zeros((32, 32, 3), np.uint8), "observation/state": np.zeros(7, np.float32)}
        client.infer({**obs, "prompt": "pick up the cube"})
        client.infer(obs)  # no prompt: the server's instruction
    finally:
        server.shutdown()
    assert policy.heard == ["pick up the cube", "the server's own"]


def test_sfbenchs_openpi_client_pads_the_history_as_the_served_policy_does():
    """A trained policy pads its history with its training actions' mid-range, not the held pose:
    sfbench's client asks the server, so the window it sends is the in-process one."""
    from robustbench_sf.api import hold_action
    from robustbench_sf.policies.base import RandomPolicy
    from robustbench_sf.policies.openpi import OpenpiPolicy
    from robustbench_sf.run.openpi_wire import OpenpiServer

    class OwnPadding(RandomPolicy):
        def pad_action(self, state):
            return hold_action(state) + np.float32(0.25)

    policy, state = OwnPadding(), np.arange(7, dtype=np.float32) / 10
    server = OpenpiServer(policy).start()
    try:
        client = OpenpiPolicy(server.address)
        client.reset()
        padded = client.pad_action(state)
    finally:
        server.shutdown()
    np.testing.assert_array_equal(padded, policy.pad_action(state))
    assert not np.array_equal(padded, hold_action(state))
