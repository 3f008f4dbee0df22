"""The GPDEE's compiled stepper (``pdem/tvd.c``), built on first use with the system C compiler.

:func:`tvd_kernel` returns the C function that advances a chunk of points through every
analysis step (:func:`pdem.gpdee.solve` calls it), or ``None`` with the reason when it cannot
be had: then the solver uses its NumPy stepper, which performs the same arithmetic and gives
the same densities (to the order of the sum over the points), 5–10 times slower.

The library is compiled once per version of ``tvd.c`` and compiler into the cache root
(``$TRAINBRIDGE_CACHE``, else ``$XDG_CACHE_HOME/trainbridge``, else ``~/.cache/trainbridge``),
in a temporary file renamed into place, so concurrent processes never load half a library.
It is built for the machine's baseline instruction set (no ``-march=native``), so a cache
shared between machines stays valid, and without floating-point contraction, so each
operation is rounded as NumPy rounds it. ``PDEM_KERNEL=numpy`` (or ``solve(kernel="numpy")``)
selects the NumPy stepper.
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

logger = logging.getLogger(__name__)

__all__ = ["LIMITER_CODES", "tvd_kernel", "kernel_problem"]

#: The limiters' numbers in ``tvd.c``.
LIMITER_CODES = {"superbee": 0, "minmod": 1, "van-leer": 2, "upwind": 3, "lax-wendroff": 4}

_SOURCE = Path(__file__).with_name("tvd.c")
_FLAGS = ("-O2", "-ffp-contract=off", "-fno-fast-math", "-fPIC", "-shared")
_loaded: tuple | None = None  # (function or None, reason)


def _cache_root() -> Path:
    if os.environ.get("TRAINBRIDGE_CACHE"):
        return Path(os.environ["TRAINBRIDGE_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(Path.home(), ".cache")
    return Path(base) / "trainbridge"


def _compiler() -> str | None:
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def _build(cc: str) -> Path:
    digest = hashlib.sha256(_SOURCE.read_bytes())
    digest.update(f"{cc}\n{' '.join(_FLAGS)}".encode())
    folder = _cache_root() / f"pdem-tvd-{digest.hexdigest()[:16]}"
    lib = folder / "libtvd.so"
    if lib.exists():
        return lib
    folder.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix="libtvd-", suffix=".so", dir=folder)
    os.close(fd)
    try:
        done = subprocess.run([cc, *_FLAGS, "-o", tmp, str(_SOURCE), "-lm"],
                              capture_output=True, text=True, timeout=120)
        if done.returncode != 0:
            raise RuntimeError(f"{Path(cc).name} failed: {done.stderr.strip()[:500]}")
        os.replace(tmp, lib)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return lib


def _load() -> tuple:
    if os.environ.get("PDEM_KERNEL", "").lower() == "numpy":
        return None, "PDEM_KERNEL=numpy"
    cc = _compiler()
    if cc is None:
        return None, "no C compiler (cc, gcc or clang) on PATH"
    try:
        lib = ctypes.CDLL(str(_build(cc)))
    except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
        return None, f"the compiled stepper could not be built or loaded: {exc}"
    fn = lib.tvd_advance
    i64, dp = ctypes.c_int64, ctypes.c_void_p
    fn.argtypes = [i64, i64, i64, dp, dp, dp, dp, ctypes.c_double, dp, ctypes.c_int, dp, dp]
    fn.restype = ctypes.c_int
    return fn, ""


def tvd_kernel():
    """The compiled ``tvd_advance`` (a ctypes function), or ``None`` (see :func:`kernel_problem`)."""
    global _loaded
    if _loaded is None:
        _loaded = _load()
        if _loaded[0] is None:
            logger.info("GPDEE: NumPy stepper (%s)", _loaded[1])
    return _loaded[0]


def kernel_problem() -> str:
    """Why :func:`tvd_kernel` is ``None`` (``""`` when it is available)."""
    tvd_kernel()
    return _loaded[1]
