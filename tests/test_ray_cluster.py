"""Against a real Ray head (`ray start --head` in its own processes, not `ray.init()` in this one):
`sfbench run --backend ray --address HOST:PORT` records what the local backend records, and the
videos its workers record come back to the driver."""
import os
import socket
import subprocess
import sys

import pandas as pd
import pytest

from robustbench_sf.store import ResultsStore

DETERMINISTIC = ["condition", "policy", "seed", "episode", "success", "steps", "failure", "params"]
RAY_CLI = [sys.executable, "-c", "import sys; from ray.scripts.scripts import main; sys.exit(main())"]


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


@pytest.fixture
def ray_head(tmp_path):
    pytest.importorskip("ray")
    port, client_port = free_port(), free_port()
    env = {**os.environ, "RAY_AUTH_MODE": "disabled", "MUJOCO_GL": "egl"}  # Ray 2.61+ wants a token otherwise
    start = subprocess.run([*RAY_CLI, "start", "--head", f"--port={port}", "--node-ip-address=127.0.0.1",
                            "--num-cpus=2", "--include-dashboard=false", "--disable-usage-stats",
                            f"--ray-client-server-port={client_port}"],
                           capture_output=True, text=True, env=env, timeout=180)
    assert start.returncode == 0, start.stdout + start.stderr
    try:
        yield f"127.0.0.1:{port}", f"ray://127.0.0.1:{client_port}", env
    finally:
        subprocess.run([*RAY_CLI, "stop", "--force"], capture_output=True, env=env, timeout=120)


def test_a_real_head_records_what_the_local_backend_records_and_returns_videos(ray_head, tmp_path):
    address, client, env = ray_head
    common = ["run", "--task", "pick_cube", "--policy", "expert", "-c", "pos", "--seeds", "42", "--episodes", "2",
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
