"""Versions of the software that produced a dataset, checkpoint or record."""
from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version


def software_versions() -> dict[str, str]:
    out = {}
    for pkg in ("sfbench", "robosuite", "mujoco", "numpy", "torch", "gymnasium"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            continue
    return out
