"""Atomic writes: every file the project writes appears whole or not at all.

A temporary file beside the target (same folder, so ``os.replace`` is a rename on one
filesystem, with the target's suffix or the one given: SB3's ``save`` appends ``.zip`` to a
name without it),
then ``os.replace`` onto the target; the temporary file never stays behind.
"""
from __future__ import annotations

import csv
import io
import os
import shutil
import uuid
from pathlib import Path

__all__ = ["write_atomically", "write_text_atomically", "copy_atomically", "cache_root", "csv_text",
           "write_rows_atomically"]


def cache_root() -> Path:
    """Where the project keeps what it can recompute (compiled kernels, solved optima).

    ``TOWCABLE_CACHE_DIR`` if set (a shared filesystem on a cluster, a container image's
    layer), else ``$XDG_CACHE_HOME/towcable``, else ``~/.cache/towcable``.
    """
    configured = os.environ.get("TOWCABLE_CACHE_DIR")
    if configured:
        return Path(configured)
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "towcable"


def write_atomically(path, write, suffix: str | None = None) -> None:
    """``write(temporary_path)``, then ``os.replace`` onto ``path``; the temporary name ends in ``suffix``
    (default: ``path``'s)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = path.suffix if suffix is None else suffix
    temporary = path.with_name(f".{path.stem}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp{suffix}")
    try:
        write(temporary)
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


def write_text_atomically(path, text: str) -> None:
    write_atomically(path, lambda temporary: temporary.write_text(text))


def save_figure_atomically(figure, path, dpi: int = 110) -> Path:
    """A Matplotlib ``figure`` to ``path`` (its format by the suffix) atomically, then closed; ``path``."""
    import matplotlib.pyplot as plt

    path = Path(path)
    write_atomically(path, lambda temporary: figure.savefig(temporary, dpi=dpi))
    plt.close(figure)
    return path


def copy_atomically(source, path) -> None:
    write_atomically(path, lambda temporary: shutil.copyfile(source, temporary))


def csv_text(rows, columns, float_format=repr) -> str:
    """Dict ``rows`` as CSV text, ``columns`` in order (a key outside them raises ``ValueError``), one
    ``\n`` per line; floats through ``float_format`` (default ``repr``: they read back exactly)."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({key: (float_format(value) if isinstance(value, float) else value) for key, value in row.items()})
    return buffer.getvalue()


def write_rows_atomically(path, rows, columns, float_format=repr) -> None:
    """:func:`csv_text` of the rows, written atomically to ``path``."""
    write_text_atomically(path, csv_text(rows, columns, float_format))
