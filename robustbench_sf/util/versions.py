"""Versions of the software that produced a dataset, checkpoint or record."""
from __future__ import annotations

from functools import lru_cache
from importlib.metadata import PackageNotFoundError, version


def software_versions() -> dict[str, str]:
    """Package -> version (looked up once per process: every episode record carries it)."""
    return dict(_versions())


@lru_cache(maxsize=1)
def _versions() -> tuple[tuple[str, str], ...]:
    out = {}
    for pkg in ("sfbench", "robosuite", "mujoco", "numpy", "torch", "gymnasium"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            continue
    return tuple(out.items())
