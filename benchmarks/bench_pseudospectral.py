"""Time the LGL pseudospectral rendezvous solve against the paper's 4314.89 s.

    python benchmarks/bench_pseudospectral.py [--constraints operational|paper] [--guess 33]

Times, in a fresh process: one whole continuation N = 30 -> 50 -> 70 -> 90 from
one final-time guess (building every NLP and solving it), then the default
multi-start over final-time guesses 25..45 s, run in this process one start
after another (the default) and in two worker processes. The paper (Sgarioto and Trivailo, IFAC
2005) took 4314.89 s for N = 30 -> 90 with DIRECT + SNOPT on a Pentium 4.
"""
import os

# One BLAS thread, set before NumPy (and CasADi's MUMPS) load: the factorizations
# are small enough that threads only contend, and the workers each take a core.
os.environ["OPENBLAS_NUM_THREADS"] = "1"

import argparse  # noqa: E402
import time  # noqa: E402

from baselines.pseudospectral import solve_rendezvous  # noqa: E402
from baselines.transcription import CONSTRAINT_SETS  # noqa: E402
from baselines.transcription_cache import clear_transcription_cache  # noqa: E402

PAPER_SECONDS = 4314.89
PAPER_FINAL_TIME, PAPER_COST = 32.78, 3.0390037


def _report(label: str, seconds: float, solution) -> None:
    print(f"{label}: {seconds:.2f} s wall, {seconds / PAPER_SECONDS:.2e} of the paper's {PAPER_SECONDS} s "
          f"({PAPER_SECONDS / seconds:.0f}x faster); t_f = {solution.final_time:.4f} s, J = {solution.cost:.7f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--constraints", choices=CONSTRAINT_SETS, default="operational")
    parser.add_argument("--guess", type=float, default=33.0, help="final-time guess of the single continuation (s)")
    parser.add_argument("--skip-multistart", action="store_true")
    args = parser.parse_args()
    print(f"{args.constraints} problem, {os.cpu_count()} CPUs; paper: t_f = {PAPER_FINAL_TIME} s, J = {PAPER_COST}")

    start = time.perf_counter()
    single = solve_rendezvous(constraints=args.constraints, final_time_guesses=(args.guess,), processes=1,
                              progress=False)
    _report(f"one continuation from {args.guess:g} s (build + solve)", time.perf_counter() - start, single)
    for stage in single.stages:
        print(f"    N = {stage['node_count']:3d}: {stage['status']}, {stage['iterations']:3d} iterations, "
              f"build {stage['build_time']:.2f} s, solve {stage['solve_time']:.2f} s")
    check = single.verify()
    print(f"    verify: max error {check['max_error_percent']:.4f} % of a state's range "
          f"(paper 1.04 %), tip miss {check['tip_miss']:.2e} m")
    if args.skip_multistart:
        return

    for processes in (1, 2):
        clear_transcription_cache()  # every run builds its NLPs
        start = time.perf_counter()
        best = solve_rendezvous(constraints=args.constraints, processes=processes, progress=False)
        _report(f"multi-start, {processes} process(es)", time.perf_counter() - start, best)
        if processes > 1:
            for record in best.starts:
                outcome = (f"t_f = {record['final_time']:.4f} s, J = {record['cost']:.7f}" if record["success"]
                           else f"failed at N = {record['stage']}")
                print(f"    guess {record['final_time_guess']:g} s: {record['status']}, {outcome}, "
                      f"{record['wall_time']:.2f} s")


if __name__ == "__main__":
    main()
