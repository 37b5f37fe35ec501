"""agents.statistics: Wilson interval, exact McNemar test, paired-t interval, against values known by hand."""
import math

import numpy as np
import pytest

from agents.statistics import mcnemar_exact, paired_difference, wilson_interval


def test_wilson_interval_known_value():
    # 8 of 10, 95 %: (p + z²/2n ± z sqrt(p(1-p)/n + z²/4n²)) / (1 + z²/n), z = 1.959964
    low, high = wilson_interval(8, 10)
    assert low == pytest.approx(0.4901624715366418, abs=1e-12)
    assert high == pytest.approx(0.9433178485456248, abs=1e-12)


def test_wilson_interval_edges():
    low, high = wilson_interval(0, 10)
    assert low == 0.0 and high == pytest.approx(0.2775327998628893, abs=1e-12)  # z²/(n + z²)
    low, high = wilson_interval(10, 10)
    assert high == 1.0 and low == pytest.approx(1 - 0.2775327998628893, abs=1e-12)
    assert all(math.isnan(x) for x in wilson_interval(0, 0))


def test_wilson_interval_rejects_bad_counts():
    with pytest.raises(ValueError, match="successes must be an integer in \\[0, trials=10\\], got 11"):
        wilson_interval(11, 10)
    with pytest.raises(ValueError, match="trials must be an integer >= 0, got -1"):
        wilson_interval(0, -1)
    with pytest.raises(ValueError, match="confidence must lie strictly between 0 and 1, got 95"):
        wilson_interval(1, 2, confidence=95)


def test_mcnemar_exact_known_table():
    # 5 both, 1 first only, 9 second only, 3 neither: p = 2 P(X <= 1), X ~ Bin(10, 1/2) = 2 * 11/1024
    first = np.array([1] * 5 + [1] * 1 + [0] * 9 + [0] * 3, dtype=bool)
    second = np.array([1] * 5 + [0] * 1 + [1] * 9 + [0] * 3, dtype=bool)
    result = mcnemar_exact(first, second)
    assert (result.both, result.first_only, result.second_only, result.neither) == (5, 1, 9, 3)
    assert result.p_value == pytest.approx(22 / 1024, abs=1e-15)
    assert result.pairs == 18 and result.difference == pytest.approx(-8 / 18)
    assert mcnemar_exact(second, first).p_value == pytest.approx(22 / 1024, abs=1e-15)


def test_mcnemar_exact_without_discordant_pairs_is_one():
    same = np.array([True, False, True])
    result = mcnemar_exact(same, same)
    assert result.p_value == 1.0 and result.difference == 0.0
    with pytest.raises(ValueError, match="same length"):
        mcnemar_exact([True, False], [True])


def test_paired_difference_known_interval():
    reference = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    differences = np.array([1.1, 1.2, 1.3, 1.4, 1.5])
    result = paired_difference(reference + differences, reference)
    # mean 1.3, sd sqrt(0.025), t_{0.975, 4} = 2.7764451051977987
    half = 2.7764451051977987 * math.sqrt(0.025 / 5)
    assert result.pairs == 5 and result.mean == pytest.approx(1.3, abs=1e-12)
    assert result.low == pytest.approx(1.3 - half, abs=1e-9) and result.high == pytest.approx(1.3 + half, abs=1e-9)


def test_paired_difference_degenerate_cases():
    constant = paired_difference([2.0, 3.0, 4.0], [1.0, 2.0, 3.0])
    assert (constant.mean, constant.low, constant.high, constant.pairs) == (1.0, 1.0, 1.0, 3)
    dropped = paired_difference([np.nan, 3.0, 5.0], [1.0, np.inf, 4.0])  # only the last pair is finite
    assert dropped.pairs == 1 and dropped.mean == 1.0 and math.isnan(dropped.low) and math.isnan(dropped.high)
    empty = paired_difference([], [])
    assert empty.pairs == 0 and math.isnan(empty.mean)
