"""Numba compilation of the environment's kernels, cached on disk where it is safe.

Compiling the kernels takes about 15 s; Numba's on-disk cache brings a new
process's first step down to about a second. But Numba checks only the source
file of the cached function itself for changes, not the files of what it calls
and inlines (the model, the gusts, the reward), so the cache goes in a directory
named by a hash of every source file of this package: any edit starts a fresh
cache.
"""
from __future__ import annotations

import contextlib
import hashlib
import os
from pathlib import Path

import numba


def _cache_directory() -> Path:
    sources = sorted(Path(__file__).parent.glob("*.py"))
    digest = hashlib.sha256(b"".join(path.read_bytes() for path in sources))
    digest.update(numba.__version__.encode())
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "towcable" / f"numba-{digest.hexdigest()[:16]}"


CACHE_DIRECTORY = _cache_directory()


@contextlib.contextmanager
def _cache_directory_for_numba():
    previous = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = str(CACHE_DIRECTORY)
    try:
        yield
    finally:
        numba.config.CACHE_DIR = previous


def cached_njit(**options):
    """``numba.njit(cache=True, **options)``, its cache in :data:`CACHE_DIRECTORY`."""

    def decorate(function):
        try:
            CACHE_DIRECTORY.mkdir(parents=True, exist_ok=True)
        except OSError:  # no writable cache: compile in every process rather than risk Numba's own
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
