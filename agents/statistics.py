"""Small statistics for comparing policies on the same seeded episodes (thin wrappers over scipy.stats).

- :func:`wilson_interval`: the Wilson score interval of a success rate
  (``scipy.stats.binomtest(...).proportion_ci(method="wilson")``, no continuity correction).
- :func:`mcnemar_exact`: the exact McNemar test of two policies' successes on the same episodes,
  a two-sided binomial test (p = 1/2) on the discordant pairs.
- :func:`paired_difference`: the mean of paired differences ``values - reference`` with a
  paired-t confidence interval (``scipy.stats.ttest_rel(...).confidence_interval()``).
- :func:`paired_columns`: both for one policy against a reference (success, miss and cost J), as the
  comparison's and the robustness study's tables report them.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy import stats

__all__ = ["McNemarResult", "PairedDifference", "finite_percentile", "mcnemar_exact", "paired_columns",
           "paired_difference", "wilson_interval"]


def _check_confidence(confidence: float) -> float:
    if not 0.0 < float(confidence) < 1.0:
        raise ValueError(f"confidence must lie strictly between 0 and 1, got {confidence!r}")
    return float(confidence)


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval ``(low, high)`` of ``successes`` out of ``trials``; ``(nan, nan)`` for no trials."""
    confidence = _check_confidence(confidence)
    if int(trials) != trials or trials < 0:
        raise ValueError(f"trials must be an integer >= 0, got {trials!r}")
    if int(successes) != successes or not 0 <= successes <= trials:
        raise ValueError(f"successes must be an integer in [0, trials={trials}], got {successes!r}")
    if trials == 0:
        return float("nan"), float("nan")
    interval = stats.binomtest(int(successes), int(trials)).proportion_ci(confidence, method="wilson")
    return float(interval.low), float(interval.high)


def _paired_arrays(first, second, name: str) -> tuple[np.ndarray, np.ndarray]:
    first, second = np.asarray(first), np.asarray(second)
    if first.ndim != 1 or first.shape != second.shape:
        raise ValueError(f"{name} needs two 1-d arrays of the same length (one entry per episode), "
                         f"got shapes {first.shape} and {second.shape}")
    return first, second


@dataclasses.dataclass(frozen=True)
class McNemarResult:
    """Outcome counts of two policies on the same episodes and the exact McNemar p-value."""

    both: int
    first_only: int
    second_only: int
    neither: int
    p_value: float

    @property
    def pairs(self) -> int:
        return self.both + self.first_only + self.second_only + self.neither

    @property
    def difference(self) -> float:
        """Success rate of the first minus that of the second (nan without pairs)."""
        return (self.first_only - self.second_only) / self.pairs if self.pairs else float("nan")


def mcnemar_exact(first_success, second_success) -> McNemarResult:
    """Exact McNemar test: two-sided binomial test of ``first_only`` out of the discordant pairs, p = 1/2.

    ``first_success`` and ``second_success`` are booleans per episode, paired by position (the same
    seeds). Without discordant pairs the p-value is 1.
    """
    first, second = _paired_arrays(first_success, second_success, "mcnemar_exact")
    first, second = first.astype(bool), second.astype(bool)
    first_only = int((first & ~second).sum())
    second_only = int((~first & second).sum())
    discordant = first_only + second_only
    p_value = float(stats.binomtest(first_only, discordant, 0.5).pvalue) if discordant else 1.0
    return McNemarResult(int((first & second).sum()), first_only, second_only, int((~first & ~second).sum()),
                         p_value)


@dataclasses.dataclass(frozen=True)
class PairedDifference:
    """Mean of ``values - reference`` over ``pairs`` finite pairs, with its confidence interval."""

    mean: float
    low: float
    high: float
    pairs: int


def paired_difference(values, reference, confidence: float = 0.95) -> PairedDifference:
    """Mean paired difference ``values - reference`` and its paired-t confidence interval.

    Pairs where either value is not finite are left out (``pairs`` counts the rest). With no pair
    everything is nan; with one the interval is nan; with identical differences it is the point.
    """
    confidence = _check_confidence(confidence)
    values, reference = _paired_arrays(values, reference, "paired_difference")
    values, reference = values.astype(float), reference.astype(float)
    keep = np.isfinite(values) & np.isfinite(reference)
    values, reference = values[keep], reference[keep]
    differences = values - reference
    nan = float("nan")
    if differences.size == 0:
        return PairedDifference(nan, nan, nan, 0)
    mean = float(differences.mean())
    if differences.size == 1:
        return PairedDifference(mean, nan, nan, 1)
    if np.ptp(differences) == 0.0:  # no spread: the t statistic is undefined, the interval is the point
        return PairedDifference(mean, mean, mean, int(differences.size))
    interval = stats.ttest_rel(values, reference).confidence_interval(confidence)
    return PairedDifference(mean, float(interval.low), float(interval.high), int(differences.size))


def paired_columns(success, reference_success, miss, reference_miss, cost_J, reference_cost_J) -> dict:
    """One policy against a reference on the same episodes, in the same order: the exact McNemar test of the
    successes and the paired differences of miss (m) and cost J, as table columns (``pairs``,
    ``success_diff``, ``policy_only``, ``reference_only``, ``mcnemar_p``, ``miss_diff_*_m``, ``miss_pairs``,
    ``cost_J_diff_*``)."""
    test = mcnemar_exact(success, reference_success)
    miss = paired_difference(miss, reference_miss)
    cost = paired_difference(cost_J, reference_cost_J)
    return {"pairs": test.pairs, "success_diff": test.difference, "policy_only": test.first_only,
            "reference_only": test.second_only, "mcnemar_p": test.p_value,
            "miss_diff_mean_m": miss.mean, "miss_diff_low_m": miss.low, "miss_diff_high_m": miss.high,
            "miss_pairs": miss.pairs,
            "cost_J_diff_mean": cost.mean, "cost_J_diff_low": cost.low, "cost_J_diff_high": cost.high}


def finite_percentile(values, q) -> float:
    """The ``q``-th percentile of the finite ``values`` (a miss, a touchdown speed: NaN where none); NaN if none
    is finite."""
    values = np.asarray([v for v in values if math.isfinite(v)])
    return float(np.percentile(values, q)) if values.size else math.nan
