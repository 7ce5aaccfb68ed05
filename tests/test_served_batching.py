"""Every wire `sfbench serve` speaks answers concurrent clients of a stateless policy with shared
forward passes, and each client gets exactly what the policy gives its window alone (its own
episode's noise included): sfbench's wire, openpi's and vla-eval's, each with sfbench's client."""
import threading

import numpy as np
import pytest

from robustbench_sf.registry import POLICIES
from robustbench_sf.train.checkpoint import load_policy

CLIENTS = 4


@pytest.fixture(scope="module")
def policy(tmp_path_factory):
    from conftest import untrained_fm_dit
    return load_policy(untrained_fm_dit(tmp_path_factory.mktemp("ckpt")))


def first_windows(policy) -> list[dict]:
    """Episode-start windows (the first frame and state repeated, the history padded), as every
    server builds from a client's first observation."""
    rng = np.random.default_rng(0)
    out = []
    for _ in range(CLIENTS):
        image = rng.integers(0, 256, (32, 32, 3), dtype=np.uint8)
        state = rng.normal(size=7).astype(np.float32)
        pad = np.asarray(policy.pad_action(state), dtype=np.float32)
        out.append({"images": np.stack([image] * policy.n_obs_steps),
                    "states": np.stack([state] * policy.n_obs_steps),
                    "history": np.stack([pad] * policy.history_steps), "instruction": ""})
    return out


def serve_sfbench(policy):
    from robustbench_sf.run.remote import PolicyServer
    server = PolicyServer(policy, max_wait_s=0.2).start()
    return "remote", server.address, server.shutdown


def serve_openpi(policy):
    pytest.importorskip("websockets")
    from robustbench_sf.run.openpi_wire import OpenpiServer
    server = OpenpiServer(policy, max_wait_s=0.2).start()
    return "openpi", server.address, server.shutdown


def serve_vla_eval(policy):
    pytest.importorskip("vla_eval", reason="vla-eval is a test extra (pip install -e .[test])")
    from robustbench_sf.run.vla_eval_server import VlaEvalServerThread
    server = VlaEvalServerThread(policy, max_wait_s=0.2)
    return "vla-eval", server.address, server.shutdown


WIRES = pytest.mark.parametrize("serve", [serve_sfbench, serve_openpi, serve_vla_eval],
                                ids=["sfbench", "openpi", "vla-eval"])


def ask_together(name: str, address: str, windows: list) -> list:
    """Each window from its own client at the same moment (rng i for window i): the answers, or the
    exception a client raised."""
    clients = [POLICIES.get(name)(address) for _ in windows]
    for c in clients:
        c.reset()
    got, barrier = [None] * len(windows), threading.Barrier(len(windows))

    def ask(i):
        barrier.wait()
        try:
            got[i] = clients[i].act(windows[i], np.random.default_rng(i))
        except Exception as exc:  # noqa: BLE001  (the test looks at it)
            got[i] = exc
    threads = [threading.Thread(target=ask, args=(i,)) for i in range(len(windows))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    for c in clients:
        getattr(c, "close", lambda: None)()
    return got


@WIRES
def test_concurrent_clients_share_forward_passes_and_get_their_own_answers(policy, serve):
    windows = first_windows(policy)
    alone = [policy.act(w, np.random.default_rng(i)) for i, w in enumerate(windows)]
    calls = []
    batched = policy.act_batch
    policy.act_batch = lambda ws, rs: calls.append(len(ws)) or batched(ws, rs)  # every forward pass goes here
    name, address, shutdown = serve(policy)
    try:
        got = ask_together(name, address, windows)
    finally:
        shutdown()
        del policy.act_batch
    assert sum(calls) == CLIENTS and len(calls) < CLIENTS, calls  # some requests shared a forward pass
    for a, g in zip(alone, got):  # a vla-eval client receives one action per observation: the chunk's first
        np.testing.assert_array_equal(a[: len(g)], g)


@WIRES
def test_a_malformed_request_fails_alone_and_never_the_batch_it_would_have_joined(policy, serve):
    windows = first_windows(policy)
    alone = [policy.act(w, np.random.default_rng(i)) for i, w in enumerate(windows)]
    bad = dict(windows[0], images=windows[0]["images"][:, :16, :16])  # 16 px where the policy takes 32
    name, address, shutdown = serve(policy)
    try:
        got = ask_together(name, address, [bad] + windows[1:])
    finally:
        shutdown()
    assert isinstance(got[0], Exception) and "16" in str(got[0]), got[0]
    for a, g in zip(alone[1:], got[1:]):
        np.testing.assert_array_equal(a[: len(g)], g)
