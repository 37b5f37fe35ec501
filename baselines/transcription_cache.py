"""The pseudospectral solver's meshes and their NLPs, built once per process.

A mesh is the node count of each LGL segment (:func:`segment_node_counts`); its NLP
(:func:`baselines.transcription.transcribe`) takes far longer to build than to re-solve,
so every process keeps the ones it built (:func:`cached_transcription`): a multi-start and
a receding-horizon controller reuse them (target and initial state are only bounds).
"""
from __future__ import annotations

import collections
import time

import numpy as np

from baselines.solver_defaults import MIN_SEGMENT_NODES
from baselines.transcription import Transcription, WindLayout, free_fractions, transcribe

__all__ = ["cached_transcription", "clear_transcription_cache", "segment_node_counts"]

# Built NLPs, per process, with the seconds each took to build.
_TRANSCRIPTIONS: collections.OrderedDict = collections.OrderedDict()
_TRANSCRIPTION_CACHE_SIZE = 64  # wind-split meshes are built per gust schedule


def cached_transcription(segment_node_counts, constraints, params, ipopt_options, wind=None,
                         touchdown="fly-through", **parametric) -> tuple[Transcription, float]:
    """The NLP on these segments and the time its build took (when it was built); ``parametric``:
    :func:`~baselines.transcription.transcribe`'s keyword arguments (``parametric``, ``terminal``, ...)."""
    key = (tuple(segment_node_counts), constraints, params, repr(sorted(ipopt_options.items())), wind, touchdown,
           repr(sorted(parametric.items())))
    if key in _TRANSCRIPTIONS:
        _TRANSCRIPTIONS.move_to_end(key)
    else:
        start = time.perf_counter()
        transcription = transcribe(segment_node_counts, constraints, params, ipopt_options, wind, touchdown,
                                   **parametric)
        _TRANSCRIPTIONS[key] = transcription, time.perf_counter() - start
        while len(_TRANSCRIPTIONS) > _TRANSCRIPTION_CACHE_SIZE:
            _TRANSCRIPTIONS.popitem(last=False)
    return _TRANSCRIPTIONS[key]


def clear_transcription_cache() -> None:
    """Forget this process's built NLPs, so that the next solves build theirs (a benchmark timing the builds)."""
    _TRANSCRIPTIONS.clear()


def segment_node_counts(layout: WindLayout | None, node_count: int, duration: float,
                        touchdown: str = "fly-through", minimum: int = MIN_SEGMENT_NODES) -> tuple:
    """``node_count`` shared among the segments in proportion to their durations (at least
    ``minimum`` each where there is more than one): those of ``layout`` and the parts
    of the free one."""
    fractions = free_fractions(touchdown)
    if (layout is None or not layout.edges) and len(fractions) == 1:
        return (node_count,)
    start = 0.0 if layout is None else layout.initial_time
    edges = [] if layout is None else list(layout.edges)
    bounds = [start, *edges]
    end = max(start + duration, bounds[-1] + 1.0)
    lengths = [*np.diff(bounds), *(fraction * (end - bounds[-1]) for fraction in fractions)]
    total = sum(lengths)
    return tuple(max(minimum, int(round(node_count * length / total))) for length in lengths)
