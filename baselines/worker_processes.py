"""Worker processes for the solvers, one core each: their start, and a pool of them.

:func:`worker_initializer` is the start of every solver worker (the multi-start's here,
the clairvoyant optimum's and the robustness study's pools): one thread in every BLAS and
OpenMP runtime. :func:`run_in_worker_processes` runs one function over several argument
tuples in ``spawn``ed workers so started.
"""
from __future__ import annotations

import concurrent.futures
import functools
import multiprocessing
import os
from collections.abc import Callable, Sequence
from typing import Any

import casadi
import threadpoolctl

__all__ = ["THREAD_VARIABLES", "worker_initializer", "run_in_worker_processes"]

# The thread-count variables a worker process sets (worker_initializer).
THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


class _CasadiOpenBLASController(threadpoolctl.OpenBLASController):
    """CasADi's own OpenBLAS (IPOPT's MUMPS calls it), which threadpoolctl does not know by its file name."""

    filename_prefixes = ("libcasadi-tp-openblas",)


@functools.cache
def _register_casadi_blas() -> None:
    threadpoolctl.register(_CasadiOpenBLASController)  # once: a second registration would list it twice


def worker_initializer() -> None:
    """A solver worker process's start: one thread in every BLAS and OpenMP runtime, so that each worker
    takes one core.

    NumPy's and SciPy's OpenBLAS may be loaded (and have read their variables) before this runs
    (the solver's modules import them), so setting ``OPENBLAS_NUM_THREADS`` now would limit
    neither: threadpoolctl sets the running libraries' pools. IPOPT's plugin, with CasADi's
    OpenBLAS, is loaded first, so that it is among them. The variables are set too, for
    libraries loaded later and for the worker's own children.
    """
    for name in THREAD_VARIABLES:
        os.environ[name] = "1"
    casadi.load_nlpsol("ipopt")
    _register_casadi_blas()
    threadpoolctl.threadpool_limits(1)


def run_in_worker_processes(function: Callable, argument_tuples: Sequence[tuple], processes: int,
                            on_done: Callable[[], Any] | None = None) -> list:
    """``function(*arguments)`` for each of ``argument_tuples`` in ``processes`` worker processes
    (``spawn``ed, started by :func:`worker_initializer`), the results in the order of ``argument_tuples``.

    ``on_done()`` is called as each call finishes (in the order they finish); ``function`` and its
    arguments must pickle. A call that raises raises here, once every call has finished.
    """
    context = multiprocessing.get_context("spawn")  # no fork of a threaded process
    with concurrent.futures.ProcessPoolExecutor(
            max_workers=processes, mp_context=context, initializer=worker_initializer) as pool:
        futures = [pool.submit(function, *arguments) for arguments in argument_tuples]
        for _ in concurrent.futures.as_completed(futures):
            if on_done is not None:
                on_done()
        return [future.result() for future in futures]
