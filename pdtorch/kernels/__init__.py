"""The compiled kernels, built once per machine: the fused objective with the PCHIP and
B-spline interpolants (``fused.cpp``) and the Chebyshev maximiser's start grid and Newton
refinement (``chebyshev.cpp``).

:func:`library` builds both sources into one library with torch's extension loader
(:func:`torch.utils.cpp_extension.load`, the installed C++ compiler and ninja) into a cache
directory keyed by the sources, the flags and the torch version (ninja is a dependency of the
package; the compiler is the system's), and loads it with
:mod:`ctypes`. The source includes no torch header, so the build takes a few seconds; every
later process finds the library in the cache and only loads it. Concurrent first builds are
serialised by the loader's lock file. ``PDTORCH_KERNEL_CACHE`` moves the cache (default
``$XDG_CACHE_HOME/pdtorch/kernels``, else ``~/.cache/pdtorch/kernels``).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import torch

from ..errors import UserError

SOURCES = [Path(__file__).with_name(name) for name in ("fused.cpp", "chebyshev.cpp")]
# No -ffast-math and no contraction into FMAs: the kernels keep torch's order of operations.
# -O3 (value-safe: it reorders no floating-point operation) vectorises the Chebyshev kernel's
# lanes: 1.5x on its refinement against -O2, measured; the objective's kernels unchanged.
FLAGS = ["-O3", "-ffp-contract=off", "-fno-fast-math"]

_LIB: ctypes.CDLL | None = None
build_seconds: float | None = None  # the build of this process, if it built the library

_P = ctypes.c_void_p
_I32, _I64, _F64 = ctypes.c_int32, ctypes.c_int64, ctypes.c_double
SIGNATURES = {
    "pdtorch_transitions": [_I32, _I32, _I32, _P, _P, _P, _I64, _I64] + [_P] * 7,
    "pdtorch_objective": [_I32, _I32, _I32, _P, _P, _P, _P, _P, _P, _P, _P, _F64, _I64, _I64]
    + [_P] * 4,
    "pdtorch_count_flops": [_I32, _I32, _I32, _P, _P, _P, _P, _P, _P],
    "pdtorch_peak_loop": [_I64, _F64, _F64],
    "pdtorch_peak_sin": [_I64, _F64],
    "pdtorch_pchip": [_I32, _P, _P, _P, _P, _P, _P, _P, _P, _I64, _P, _P, _P],
    "pdtorch_bspline": [_I32, _P, _P, _P, _P, _P, _P, _P, _P, _I64, _P, _P, _P],
    "pdtorch_chebyshev_starts": [_I32, _I32, _P, _P, _I32, _P, _I32, _P],
    "pdtorch_chebyshev_refine": [_I32, _I32, _I32, _P, _P, _P, _P, _I32, _I32, _P, _I32, _P],
}


class KernelBuildError(UserError):
    """The fused kernels could not be built (no compiler, no ninja, a compile error)."""


def cache_dir() -> Path:
    """Where built kernels are kept, one subdirectory per source version."""
    env = os.environ.get("PDTORCH_KERNEL_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "pdtorch" / "kernels"


def library_name() -> str:
    """The library's name: a digest of the sources, the flags and the torch version."""
    digest = hashlib.sha256(b"".join(source.read_bytes() for source in SOURCES))
    digest.update(" ".join(FLAGS + [torch.__version__]).encode())
    return f"pdtorch_fused_{digest.hexdigest()[:12]}"


def library() -> ctypes.CDLL:
    """The loaded kernel library, built first if this machine has not built it yet."""
    global _LIB, build_seconds
    if _LIB is not None:
        return _LIB
    name = library_name()
    directory = cache_dir() / name
    path = directory / f"{name}.so"
    lib = None
    if path.exists() and not (directory / "lock").exists():  # built before: the common case
        try:
            lib = ctypes.CDLL(str(path))
        except OSError:  # unreadable: rebuild
            lib = None
    if lib is None:
        lib = _build(name, directory, path)
    for fn, args in SIGNATURES.items():
        getattr(lib, fn).argtypes = args
        getattr(lib, fn).restype = _F64 if fn.startswith("pdtorch_peak") else ctypes.c_int
    _LIB = lib
    return lib


# A build lock older than this was left by a killed build (torch's loader would wait on it).
STALE_LOCK_SECONDS = 600


def _build(name: str, directory: Path, path: Path) -> ctypes.CDLL:
    """Build the library with torch's loader (which serialises concurrent builds) and load it."""
    global build_seconds
    directory.mkdir(parents=True, exist_ok=True)
    lock = directory / "lock"
    if lock.exists() and time.time() - lock.stat().st_mtime > STALE_LOCK_SECONDS:
        lock.unlink(missing_ok=True)
    from torch.utils import cpp_extension

    # the loader runs `ninja` from PATH: put this interpreter's scripts (the ninja package's)
    # first, for a pdtorch started by its full path without an activated venv
    scripts = str(Path(sys.executable).parent)
    os.environ["PATH"] = os.pathsep.join([scripts, os.environ.get("PATH", "")])
    start = time.perf_counter()
    try:
        cpp_extension.load(
            name=name,
            sources=[str(source) for source in SOURCES],
            extra_cflags=FLAGS,
            build_directory=str(directory),
            is_python_module=False,
            verbose=False,
        )
    except (RuntimeError, OSError, ImportError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise KernelBuildError(
            f"building the fused objective's kernels in {directory} failed ({first}); "
            "set `evaluation: {objective: eager}` in the config to run without them"
        ) from exc
    build_seconds = time.perf_counter() - start
    return ctypes.CDLL(str(path))


def interpolate(
    function: str, tables: Sequence[torch.Tensor], x: torch.Tensor, *, gradient: bool
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """A compiled V_hat ``function(n, *tables, count, x, values, grad)`` at states ``x``
    ``(B, n)``: values ``(B,)`` and, with ``gradient``, dV/dx ``(B, n)`` (float64)."""
    x = x.detach().to(torch.float64).contiguous()
    count, n = x.shape
    values = torch.empty(count, dtype=torch.float64)
    grad = torch.empty(count, n, dtype=torch.float64) if gradient else None
    args = [pointer(t) for t in tables] + [count, pointer(x), pointer(values), pointer(grad)]
    status = getattr(library(), function)(n, *args)
    if status != 0:
        raise RuntimeError(f"{function} on a {n}-D V-function failed ({status})")
    return values, grad


def pointer(t: torch.Tensor | None) -> int | None:
    """The data pointer of a contiguous tensor (None for None)."""
    if t is None:
        return None
    if not t.is_contiguous():
        raise ValueError("kernel arguments must be contiguous")
    return t.data_ptr()
