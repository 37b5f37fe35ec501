"""Numba compilation of the environment's kernels, cached on disk where it is safe.

Compiling the kernels takes about 15 s; Numba's on-disk cache brings a new
process's first step down to about a second. But Numba checks only the source
file of the cached function itself for changes, not the files of what it calls
and inlines (the model, the gusts, the reward), so the cache goes in a directory
named by a hash of the kernels' own sources (:data:`KERNEL_SOURCES`) and of the
numba, llvmlite and NumPy versions: an edit to any of them starts a fresh cache, an
edit elsewhere (the command line, the docs) does not.

The directory is ``numba-<hash>`` in :func:`towcable_env.files.cache_root`
(``TOWCABLE_CACHE_DIR`` overrides it). If it cannot be written (a cache made by
another user, a read-only home), the kernels compile in memory in every process,
with one warning, never an exception. ``towcable warmup`` compiles them ahead
(it steps a one-row vector env).
"""
from __future__ import annotations

import contextlib
import hashlib
import tempfile
import warnings
from pathlib import Path

import llvmlite
import numba
import numpy

from .files import cache_root

#: The files whose functions the kernels compile or inline.
KERNEL_SOURCES = ("chain.py", "gusts.py", "integrator.py", "jit.py", "kernel.py", "model.py", "observation.py", "reward.py",
                  "sincos.py", "turbulence.py")


def _cache_directory() -> Path:
    here = Path(__file__).parent
    digest = hashlib.sha256(b"".join((here / name).read_bytes() for name in KERNEL_SOURCES))
    for version in (numba.__version__, llvmlite.__version__, numpy.__version__):
        digest.update(version.encode() + b"\0")
    return cache_root() / f"numba-{digest.hexdigest()[:16]}"


CACHE_DIRECTORY = _cache_directory()
_usable: dict[Path, bool] = {}


def cache_is_usable(directory: Path | None = None) -> bool:
    """Whether ``directory`` (default :data:`CACHE_DIRECTORY`) can hold Numba's cache: created and written
    to here. The first time it cannot, one ``RuntimeWarning`` says why and what to do."""
    directory = CACHE_DIRECTORY if directory is None else Path(directory)
    if directory not in _usable:
        try:
            directory.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile(dir=directory, prefix=".probe-"):
                pass
            _usable[directory] = True
        except OSError as error:
            _usable[directory] = False
            warnings.warn(f"the kernel cache {directory} cannot be written ({error}); the kernels compile in "
                          "memory in every process (about 15 s); set TOWCABLE_CACHE_DIR to a writable directory",
                          RuntimeWarning, stacklevel=3)
    return _usable[directory]


@contextlib.contextmanager
def _cache_directory_for_numba():
    previous = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = str(CACHE_DIRECTORY)
    try:
        yield
    finally:
        numba.config.CACHE_DIR = previous


def cached_njit(**options):
    """``numba.njit(cache=True, **options)``, its cache in :data:`CACHE_DIRECTORY`, or without a cache there
    where that directory cannot be written."""

    def decorate(function):
        if not cache_is_usable():
            return numba.njit(**options)(function)
        with _cache_directory_for_numba():
            return numba.njit(cache=True, **options)(function)

    return decorate


def with_callees(function, **callees):
    """``function`` with the named module-level callees replaced (for example by their compiled versions).

    Numba compiles a call to a plain Python function only if that function is itself
    compiled; this lets a pure function of another module be compiled as written there.
    """
    return type(function)(function.__code__, {**function.__globals__, **callees})
