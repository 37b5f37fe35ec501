import math

import numba
import numpy as np
import pytest

from towcable_env.sincos import sincos

compiled = numba.njit(sincos)


@pytest.mark.parametrize("span", [1.0, 4 * math.pi, 1e3, 1e5])
@pytest.mark.parametrize("implementation", [sincos, compiled], ids=["python", "numba"])
def test_within_one_ulp_of_libm(span, implementation):
    for x in np.random.default_rng(int(span)).uniform(-span, span, 5000):
        sine, cosine = implementation(float(x))
        assert abs(sine - math.sin(x)) <= math.ulp(abs(math.sin(x)))
        assert abs(cosine - math.cos(x)) <= math.ulp(abs(math.cos(x)))


def test_quadrant_edges_and_signs():
    for k in range(-8, 9):
        for x in (k * math.pi / 4, k * math.pi / 2, math.nextafter(k * math.pi / 4, math.inf)):
            sine, cosine = sincos(x)
            assert sine == pytest.approx(math.sin(x), abs=2e-16)
            assert cosine == pytest.approx(math.cos(x), abs=2e-16)
    assert sincos(0.0) == (0.0, 1.0)


def test_non_finite_input_gives_nan():
    for x in (math.nan, math.inf, -math.inf):
        assert all(math.isnan(v) for v in compiled(x))

