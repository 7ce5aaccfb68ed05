"""What made a checkpoint or a row: this machine (CPU model, threads) and this code (the commit
when the package is a git checkout, and always a content hash of the installed source).

The code hash is the same for an editable checkout and a wheel built from it: it covers every file
of sfbench's packages (``*.py`` and the package data, not ``__pycache__``), named by package, so
``source_identity()["code_hash"]`` in a training log can be matched against any commit
(``code_hash_of_commit``) even when the code ran from a non-editable install that knows no commit.
"""
from __future__ import annotations

import hashlib
import importlib.util
import platform
import subprocess
from functools import lru_cache
from pathlib import Path

from robustbench_sf.errors import SfbenchError

PACKAGE_DIRS = {"robustbench_sf": "robustbench_sf", "robustbench_sf.tasks": "tasks",
                "robustbench_sf.perturbations": "perturbations", "robustbench_sf.policies": "policies",
                "robustbench_sf.protocols": "protocols"}
"""Each installed package -> its directory in the repository (pyproject's package-dir). A package's
sub-packages that are not named here (policies.nn, ...) are hashed as part of it."""


def cpu_model() -> str:
    """This machine's CPU model name (Linux /proc/cpuinfo), else ``platform.processor()``."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def blas_core() -> str | None:
    """The kernel family numpy's bundled OpenBLAS chose for this CPU ('Haswell', 'Zen',
    'SkylakeX', 'Cooperlake', ...; ``OPENBLAS_CORETYPE`` overrides it), None for another BLAS.
    An episode's exact actions, and so demo sets and checkpoints, follow it, not the CPU's model
    name: the same keys gave one digest on an AMD EPYC whose OpenBLAS ran Zen kernels and another
    on an AMD EPYC and an Intel Xeon that ran AVX-512 ones (and the first again here under
    ``OPENBLAS_CORETYPE=Haswell``)."""
    import ctypes

    import numpy

    for lib in sorted(Path(numpy.__file__).parent.parent.glob("numpy.libs/libopenblas*.so*")):
        try:
            handle = ctypes.CDLL(str(lib))
        except OSError:
            continue
        for symbol in ("openblas_get_corename64_", "openblas_get_corename"):
            fn = getattr(handle, symbol, None)
            if fn is not None:
                fn.restype = ctypes.c_char_p
                return fn().decode()
    return None


def gl_renderer() -> str | None:
    """The OpenGL renderer that draws camera images in this environment (MUJOCO_GL), e.g.
    'llvmpipe (LLVM 15.0.6, 256 bits), Mesa 22.3.6': said beside a demo set, since the pixels are
    the renderer's. None where no GL context can be made. Makes (and frees) its own 1 x 1
    context: call it when no simulator is rendering in this thread."""
    try:
        import mujoco
        from OpenGL import GL

        ctx = mujoco.GLContext(1, 1)
        try:
            ctx.make_current()
            name = GL.glGetString(GL.GL_RENDERER).decode()
            version = GL.glGetString(GL.GL_VERSION).decode()
        finally:
            ctx.free()
    except Exception:  # noqa: BLE001 - no display, no EGL: the field is then unknown, not an error
        return None
    mesa = version.split("Mesa ", 1)[1].split()[0] if "Mesa " in version else None
    return f"{name}, Mesa {mesa}" if mesa else name


def check_rendering() -> None:
    """One-line ``SfbenchError`` if no OpenGL context can be made with this process's MUJOCO_GL
    (OSMesa or EGL absent): a machine that cannot draw a camera image is an error before any
    episode, never a recorded policy fault."""
    import gc
    import os
    import sys

    reason = None
    hook, sys.unraisablehook = sys.unraisablehook, lambda unraisable: None  # a half-made context's __del__
    try:
        import mujoco

        mujoco.GLContext(1, 1).free()
    except Exception as exc:  # noqa: BLE001 - the backend's own error names what is missing
        reason = str(exc).split(". ")[0].strip() or type(exc).__name__
    finally:
        gc.collect()
        sys.unraisablehook = hook
    if reason is not None:
        backend = os.environ.get("MUJOCO_GL", "(unset)")
        raise SfbenchError(f"MUJOCO_GL={backend} cannot render on this machine ({reason}); "
                           f"MUJOCO_GL=egl works headless where EGL is installed") from None


def machine() -> dict:
    """{"cpu": model name, "threads": torch's intra-op threads} of this process."""
    import torch

    return {"cpu": cpu_model(), "threads": torch.get_num_threads()}


def _files(root: Path, own: set[Path]) -> list[Path]:
    """Every file under ``root`` except caches and what lies in another named package's directory."""
    out = []
    for path in sorted(root.rglob("*")):
        parts = path.relative_to(root).parts
        inside_other = any(root.joinpath(*parts[:i]) in own for i in range(1, len(parts)))
        if path.is_file() and "__pycache__" not in parts and path.suffix != ".pyc" and not inside_other:
            out.append(path)
    return out


def _digest(named: dict[str, bytes]) -> str:
    h = hashlib.blake2b(digest_size=8)
    for name in sorted(named):
        h.update(name.encode() + b"\0" + hashlib.blake2b(named[name], digest_size=16).digest())
    return h.hexdigest()


@lru_cache(maxsize=1)
def code_hash() -> str:
    """16-hex content hash of the sfbench source this process imports (see the module docstring)."""
    roots = {}
    for package in PACKAGE_DIRS:
        spec = importlib.util.find_spec(package)
        roots[package] = Path(list(spec.submodule_search_locations)[0]).resolve()
    own = set(roots.values())
    named = {}
    for package, root in roots.items():
        for path in _files(root, own):
            named[f"{package}/{path.relative_to(root).as_posix()}"] = path.read_bytes()
    return _digest(named)


def code_hash_of_commit(repo: str | Path, commit: str) -> str:
    """``code_hash`` of the source at ``commit`` of the git repository ``repo`` (no checkout)."""
    def git(*args, feed: bytes | None = None) -> bytes:
        return subprocess.run(["git", "-C", str(repo), *args], input=feed, check=True, capture_output=True,
                              timeout=60).stdout

    blobs = {}  # name by package -> blob id
    for package, folder in PACKAGE_DIRS.items():
        others = [d for p, d in PACKAGE_DIRS.items() if p != package and d.startswith(folder + "/")]
        for line in git("ls-tree", "-r", commit, "--", folder).decode().splitlines():
            meta, path = line.split("\t", 1)
            rel = path[len(folder) + 1:]
            if "__pycache__" in rel.split("/") or rel.endswith(".pyc") or any(path.startswith(o + "/") for o in others):
                continue
            blobs[f"{package}/{rel}"] = meta.split()[2]
    out, named = git("cat-file", "--batch", feed="".join(b + "\n" for b in blobs.values()).encode()), {}
    at = 0
    for name in blobs:  # each answer: "<id> blob <size>\n<bytes>\n", in the order asked
        header_end = out.index(b"\n", at)
        size = int(out[at:header_end].split()[2])
        named[name] = out[header_end + 1:header_end + 1 + size]
        at = header_end + 1 + size + 1
    return _digest(named)


@lru_cache(maxsize=1)
def source_identity() -> dict:
    """{"commit", "clean", "code_hash"}: ``commit`` is HEAD of the git work tree the imported package
    lies in (an editable install, or a venv inside a checkout), ``clean`` whether the imported source
    is exactly that commit's (same code hash); outside any checkout (a wheel) both are None and the
    code hash alone identifies the source."""
    here = Path(importlib.util.find_spec("robustbench_sf").origin).resolve().parent
    commit, clean = None, None
    try:
        top, head = subprocess.run(["git", "-C", str(here), "rev-parse", "--show-toplevel", "HEAD"], check=True,
                                   capture_output=True, text=True, timeout=10).stdout.split()
        if (Path(top) / "pyproject.toml").is_file():
            commit = head
            clean = code_hash_of_commit(top, head) == code_hash()
    except (OSError, ValueError, subprocess.SubprocessError):
        pass
    return {"commit": commit, "clean": clean, "code_hash": code_hash()}
