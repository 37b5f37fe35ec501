"""The benchmarks' CSV: one row per measurement, with the machine, the commit and the settings it ran at.

Every ``benchmarks/bench_*.py --csv PATH`` writes :data:`COLUMNS` through
:func:`write_benchmark_csv` (atomically: :func:`towcable_env.files.write_rows_atomically`),
besides what it prints. ``peer`` names the measurement a row is set against (in the same
run) and ``ratio_to_peer`` is this row's value over the peer's; both are empty where a
row has none. The site's speed page reads these files (``docs/results/speed_*.csv``).
"""
from __future__ import annotations

import datetime
import os
import platform
import subprocess
from pathlib import Path

from towcable_env.files import write_rows_atomically

__all__ = ["COLUMNS", "machine", "commit", "row", "timing_arguments", "write_benchmark_csv"]

COLUMNS = ("case", "measure", "value", "unit", "peer", "ratio_to_peer", "machine", "commit", "date", "settings")
_ROOT = Path(__file__).resolve().parents[1]


def machine() -> str:
    """The processor, the CPU count, the OS and Python, e.g. ``x86_64, 2 CPUs, Linux, Python 3.11.9``."""
    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, {platform.system()}, "
            f"Python {platform.python_version()}")


def timing_arguments(description: str, seconds: float, runs: bool = False):
    """The arguments of a benchmark that times each measurement for ``--seconds`` (default ``seconds``) and may
    write ``--csv PATH``; with ``runs``, also ``--runs N`` (default 1: how many times to measure every case).
    ``--seconds`` not above 0 or ``--runs`` below 1 is the parser's error naming it."""
    import argparse

    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--seconds", type=float, default=seconds, help="time per measurement")
    if runs:
        parser.add_argument("--runs", type=int, default=1, help="measure every case this many times (median)")
    parser.add_argument("--csv", default=None, metavar="PATH", help="also write the rows there (CSV)")
    args = parser.parse_args()
    if not args.seconds > 0:
        parser.error(f"--seconds must be a time > 0 s, got {args.seconds}")
    if runs and args.runs < 1:
        parser.error(f"--runs must be a whole number of runs >= 1, got {args.runs}")
    return args


def commit() -> str:
    """The checkout's commit (short hash), ``+changes`` where tracked files differ from it; ``unknown`` outside git."""
    def git(*arguments) -> str:
        return subprocess.run(["git", "--no-optional-locks", "-C", str(_ROOT), *arguments], capture_output=True,
                              text=True, check=True, timeout=30).stdout.strip()

    try:
        head = git("rev-parse", "--short", "HEAD")
        changed = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return f"{head}+changes" if changed else head


def row(case: str, measure: str, value: float, unit: str, peer: str = "", peer_value: float | None = None) -> dict:
    """One measurement; ``peer_value`` (the peer's, in the same unit) gives ``ratio_to_peer``."""
    if peer_value is not None and not peer:
        raise ValueError(f"{case}, {measure}: a peer value ({peer_value!r}) needs the peer's name")
    ratio = float(value) / float(peer_value) if peer_value else ""
    return {"case": case, "measure": measure, "value": float(value), "unit": unit, "peer": peer,
            "ratio_to_peer": ratio}


def write_benchmark_csv(path, rows, settings: str) -> Path:
    """``rows`` (:func:`row`'s) with the machine, the commit, today's date (UTC) and ``settings`` (the run's
    arguments, as text), written atomically to ``path``."""
    if not rows:
        raise ValueError(f"no rows to write to {path}")
    context = {"machine": machine(), "commit": commit(),
               "date": datetime.datetime.now(datetime.timezone.utc).date().isoformat(), "settings": settings}
    write_rows_atomically(path, [{**entry, **context} for entry in rows], COLUMNS)
    print(f"wrote {path}")
    return Path(path)
