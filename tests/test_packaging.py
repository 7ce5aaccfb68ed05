"""The built wheel installs one namespace and works from a directory with its own tasks/ and policies/."""
from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(out),
                    str(ROOT)], check=True, capture_output=True)
    return next(out.glob("sfbench-*.whl"))


def top_level_packages(wheel: Path) -> set[str]:
    names = zipfile.ZipFile(wheel).namelist()
    return {n.split("/")[0] for n in names if not n.split("/")[0].endswith((".dist-info", ".data"))}


def test_wheel_installs_only_the_robustbench_sf_namespace(wheel):
    assert top_level_packages(wheel) == {"robustbench_sf"}
    names = zipfile.ZipFile(wheel).namelist()
    assert "robustbench_sf/tasks/assets/hinged_box.xml" in names
    assert "robustbench_sf/policies/slotflow/policy.py" in names


def test_wheel_runs_beside_a_users_own_tasks_and_policies(wheel, tmp_path):
    """A fresh venv sees the dependencies of this one (a .pth line, not its site dir, so the editable
    install of the checkout stays invisible) and the wheel; the user's cwd holds decoy packages."""
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    purelib = "import sysconfig; print(sysconfig.get_path('purelib'))"
    site = Path(subprocess.run([str(venv / "bin" / "python"), "-c", purelib],
                               check=True, capture_output=True, text=True).stdout.strip())
    deps = [p for p in sys.path if p.endswith("site-packages")] or [sysconfig.get_path("purelib")]
    (site / "deps.pth").write_text("".join(p + "\n" for p in deps))
    subprocess.run([sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python"), "install", "-q",
                    "--no-deps", "--no-index", str(wheel)], check=True, capture_output=True)
    user = tmp_path / "project"
    for pkg in ("tasks", "policies", "perturbations", "protocols"):
        (user / pkg).mkdir(parents=True)
        (user / pkg / "__init__.py").write_text("raise ImportError('the user\\'s own package was imported')\n")
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": str(user)}
    run = lambda *args: subprocess.run([str(venv / "bin" / "sfbench"), *args], cwd=user, env=env,  # noqa: E731
                                       capture_output=True, text=True, timeout=600)
    listing = run("list")
    assert listing.returncode == 0, listing.stderr[-2000:]
    assert "close_box" in listing.stdout and "a2a" in listing.stdout
    where = subprocess.run([str(venv / "bin" / "python"), "-c",
                            "import robustbench_sf.tasks.close_box as m; print(m.__file__)"],
                           cwd=user, env=env, capture_output=True, text=True, check=True).stdout
    assert str(venv) in where
    episode = run("run", "--task", "close_box", "--policy", "expert", "--episodes", "1", "--seeds", "42",
                  "--profile", "test", "--results", str(tmp_path / "runs"))
    assert episode.returncode == 0, episode.stdout[-2000:] + episode.stderr[-2000:]
    assert list((tmp_path / "runs").rglob("ep00000.parquet"))
