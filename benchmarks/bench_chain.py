"""The N-link cable's equations: the O(N) recursion against assembling the mass matrix and solving it.

Run by hand:  python benchmarks/bench_chain.py  [--seconds 1] [--csv docs/results/speed_chain.csv]

BLAS threads are pinned to one before NumPy loads (the machine is shared). Both are the Numba-compiled
scalar functions of ``towcable_env.chain`` (:func:`~towcable_env.chain.chain_equations_numba`, the
articulated-body recursion, and :func:`~towcable_env.chain.dense_chain_equations_numba`, Kane's
``N x N`` mass matrix solved with ``numpy.linalg.solve``), each called in a compiled loop over 256
random states, at N = 2, 4, 8, 16 and 32 links; at N = 2 the two-link model's compiled equations
(``towcable_env.model.make_equations``) are timed too. The figures are evaluations per second and
their ratios in the same run. ``--csv`` writes the rows (``benchmarks/bench_results.py``): each
dense solve against the recursion at the same N, the two-link model against the recursion at N = 2.
"""
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import math  # noqa: E402
import time  # noqa: E402

import numba  # noqa: E402
import numpy as np  # noqa: E402

from towcable_env.chain import chain_equations_numba, dense_chain_equations_numba  # noqa: E402
from towcable_env.model import DEFAULT_PARAMS, make_equations  # noqa: E402

LINKS = (2, 4, 8, 16, 32)
_two_link_given_trig = numba.njit(error_model="numpy")(make_equations(math.sin, math.cos, math.sqrt)[1])


@numba.njit
def _recursion_loop(states, controls, winds, rates, p, links, repeats):
    out, work = np.empty(states.shape[1]), np.empty(6 * links)
    total = 0.0
    for _ in range(repeats):
        for i in range(states.shape[0]):
            chain_equations_numba(states[i], controls[i], winds[i], rates[i], p, links, out, work)
            total += out[links + 5]
    return total


@numba.njit
def _dense_loop(states, controls, winds, rates, p, links, repeats):
    out = np.empty(states.shape[1])
    total = 0.0
    for _ in range(repeats):
        for i in range(states.shape[0]):
            dense_chain_equations_numba(states[i], controls[i], winds[i], rates[i], p, links, out)
            total += out[links + 5]
    return total


@numba.njit
def _two_link_loop(states, controls, winds, rates, p, links, repeats):
    total = 0.0
    for _ in range(repeats):
        for i in range(states.shape[0]):
            state = states[i]
            total += _two_link_given_trig(state, math.sin(state[2]), math.cos(state[2]), math.sin(state[3]),
                                          math.cos(state[3]), controls[i], winds[i], rates[i], p)[7]
    return total


def random_inputs(links: int, count: int = 256, seed: int = 0):
    """States over the operating envelope (angles within 1.2 rad, rates within 0.2 rad/s), controls, winds."""
    rng = np.random.default_rng(seed)
    states = np.column_stack([
        rng.uniform(-500, 3000, count), rng.uniform(-1400, 100, count), rng.uniform(-1.2, 1.2, (count, links)),
        rng.uniform(10, 2500, count), rng.uniform(30, 100, count), rng.uniform(-15, 15, count),
        rng.uniform(-0.2, 0.2, (count, links)), rng.uniform(-20, 20, count)])
    return (states, rng.uniform(-7.5, 7.5, (count, 3)), rng.uniform(-8, 8, (count, 2)),
            rng.uniform(-4, 4, (count, 2)))


def evaluations_per_second(loop, links: int, seconds: float) -> float:
    inputs = random_inputs(links)
    p = DEFAULT_PARAMS.as_vector()
    loop(*inputs, p, links, 1)  # compile
    repeats, elapsed = 1, 0.0
    while elapsed < 0.1 * seconds:  # size a run, then take the best of a few
        repeats *= 2
        start = time.perf_counter()
        loop(*inputs, p, links, repeats)
        elapsed = time.perf_counter() - start
    best = math.inf
    deadline = time.perf_counter() + seconds
    while time.perf_counter() < deadline:
        start = time.perf_counter()
        loop(*inputs, p, links, repeats)
        best = min(best, time.perf_counter() - start)
    return repeats * len(inputs[0]) / best


def main() -> None:
    from bench_results import machine, row, timing_arguments

    args = timing_arguments(__doc__.splitlines()[0], 1.0)
    print(f"machine: {machine()}, OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}, 256 random states")

    rows = []
    two_link = evaluations_per_second(_two_link_loop, 2, args.seconds)
    print(f"{'links':>5s} {'recursion /s':>14s} {'dense solve /s':>15s} {'dense / recursion':>18s}")
    for links in LINKS:
        recursion = evaluations_per_second(_recursion_loop, links, args.seconds)
        dense = evaluations_per_second(_dense_loop, links, args.seconds)
        print(f"{links:5d} {recursion:14,.0f} {dense:15,.0f} {dense / recursion:18.3f}")
        rows.append(row(f"recursion N={links}", "evaluations/s", recursion, "1/s"))
        rows.append(row(f"dense solve N={links}", "evaluations/s", dense, "1/s", f"recursion N={links}", recursion))
        if links == 2:
            rows.append(row("two-link model", "evaluations/s", two_link, "1/s", "recursion N=2", recursion))
            print(f"the two-link model's equations: {two_link:,.0f} /s, {two_link / recursion:.3f} x the recursion at N = 2")
    if args.csv:
        from bench_results import write_benchmark_csv

        write_benchmark_csv(args.csv, rows, f"seconds={args.seconds:g}, one core, OPENBLAS_NUM_THREADS="
                                            f"{os.environ['OPENBLAS_NUM_THREADS']}, 256 random states")


if __name__ == "__main__":
    main()
