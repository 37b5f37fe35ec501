"""Time the LGL pseudospectral rendezvous solve against the paper's 4314.89 s.

    python benchmarks/bench_pseudospectral.py [--constraints operational|paper] [--guess 33] [--csv PATH]

Times, in a fresh process: one whole continuation N = 30 -> 50 -> 70 -> 90 from
one final-time guess (building every NLP and solving it), then the default
multi-start over final-time guesses 25..45 s, run in this process one start
after another (the default) and in two worker processes. The paper (Sgarioto and Trivailo, IFAC
2005) took 4314.89 s for N = 30 -> 90 with DIRECT + SNOPT on a Pentium 4
(``baselines.experiment.PAPER``). ``--csv`` writes the rows (``benchmarks/bench_results.py``):
wall times, t_f, J and the re-integration check, each against the paper's.
"""
import os

# One BLAS thread, set before NumPy (and CasADi's MUMPS) load: the factorizations
# are small enough that threads only contend, and the workers each take a core.
os.environ["OPENBLAS_NUM_THREADS"] = "1"

import argparse  # noqa: E402
import time  # noqa: E402

from baselines.experiment import PAPER, PAPER_NODE_COUNTS  # noqa: E402
from baselines.pseudospectral import solve_rendezvous  # noqa: E402
from baselines.transcription import CONSTRAINT_SETS  # noqa: E402
from baselines.transcription_cache import clear_transcription_cache  # noqa: E402

PAPER_SECONDS = PAPER["solve_seconds"]
PAPER_FINAL_TIME, PAPER_COST = PAPER["final_time"], PAPER["cost"]
PAPER_PEER = "the paper (DIRECT + SNOPT on a Pentium 4)"


def _report(label: str, seconds: float, solution) -> None:
    print(f"{label}: {seconds:.2f} s wall, {seconds / PAPER_SECONDS:.2e} of the paper's {PAPER_SECONDS} s "
          f"({PAPER_SECONDS / seconds:.0f}x faster); t_f = {solution.final_time:.4f} s, J = {solution.cost:.7f}")


def solution_rows(case: str, seconds: float, solution, check: dict | None = None) -> list[dict]:
    """The CSV's rows of one timed solve (``check``: its ``verify()``, rows of the re-integration when given),
    each against the paper's figure."""
    from bench_results import row

    rows = [row(case, "wall time (build + solve)", seconds, "s", PAPER_PEER, PAPER_SECONDS),
            row(case, "t_f", solution.final_time, "s", PAPER_PEER, PAPER_FINAL_TIME),
            row(case, "J", solution.cost, "", PAPER_PEER, PAPER_COST)]
    if check is not None:
        rows += [row(case, "re-integration largest difference", check["max_error_percent"], "% of range", PAPER_PEER,
                     PAPER["verification_error_percent"]),
                 row(case, "re-integrated tip miss", check["tip_miss"], "m")]
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--constraints", choices=CONSTRAINT_SETS, default="operational")
    parser.add_argument("--guess", type=float, default=33.0, help="final-time guess of the single continuation (s)")
    parser.add_argument("--nodes", type=int, nargs="+", default=list(PAPER_NODE_COUNTS),
                        help="mesh continuation (default: the paper's, %(default)s)")
    parser.add_argument("--skip-multistart", action="store_true")
    parser.add_argument("--csv", default=None, metavar="PATH", help="also write the rows there (CSV)")
    args = parser.parse_args()
    print(f"{args.constraints} problem, {os.cpu_count()} CPUs; paper: t_f = {PAPER_FINAL_TIME} s, J = {PAPER_COST}")
    nodes = tuple(args.nodes)
    mesh = " -> ".join(map(str, nodes))

    start = time.perf_counter()
    single = solve_rendezvous(node_counts=nodes, constraints=args.constraints, final_time_guesses=(args.guess,),
                              processes=1, progress=False)
    seconds = time.perf_counter() - start
    _report(f"one continuation from {args.guess:g} s (build + solve)", seconds, single)
    for stage in single.stages:
        print(f"    N = {stage['node_count']:3d}: {stage['status']}, {stage['iterations']:3d} iterations, "
              f"build {stage['build_time']:.2f} s, solve {stage['solve_time']:.2f} s")
    check = single.verify()
    print(f"    verify: max error {check['max_error_percent']:.4f} % of a state's range "
          f"(paper 1.04 %), tip miss {check['tip_miss']:.2e} m")
    rows = solution_rows(f"one continuation N = {mesh} from {args.guess:g} s", seconds, single, check)
    for processes in () if args.skip_multistart else (1, 2):
        clear_transcription_cache()  # every run builds its NLPs
        start = time.perf_counter()
        best = solve_rendezvous(node_counts=nodes, constraints=args.constraints, processes=processes, progress=False)
        seconds = time.perf_counter() - start
        _report(f"multi-start, {processes} process(es)", seconds, best)
        guesses = " ".join(f"{record['final_time_guess']:g}" for record in best.starts)
        rows += solution_rows(f"multi-start N = {mesh} (guesses {guesses} s; {processes} process(es))", seconds, best)
        if processes > 1:
            for record in best.starts:
                outcome = (f"t_f = {record['final_time']:.4f} s, J = {record['cost']:.7f}" if record["success"]
                           else f"failed at N = {record['stage']}")
                print(f"    guess {record['final_time_guess']:g} s: {record['status']}, {outcome}, "
                      f"{record['wall_time']:.2f} s")
    if args.csv:
        from bench_results import write_benchmark_csv

        write_benchmark_csv(args.csv, rows, f"constraints={args.constraints}, nodes={' '.join(map(str, nodes))}, "
                                            f"guess={args.guess:g} s, multi-start={not args.skip_multistart}, "
                                            "OPENBLAS_NUM_THREADS=1")


if __name__ == "__main__":
    main()
