import math

import numpy as np
import pytest

from scipy.integrate import solve_ivp

from towcable_env.gusts import (GUST_SHAPES, Gust, GustSampler, GustSchedule, gust_response, gust_shape, next_breakpoint,
                                 wind_and_rate)


@pytest.mark.parametrize("code", range(len(GUST_SHAPES)))
def test_shape_slope_is_the_derivative_of_the_value(code):
    for phase in np.linspace(0.01, 0.99, 17):
        step = 1e-6
        numeric = (gust_shape(code, phase + step)[0] - gust_shape(code, phase - step)[0]) / (2 * step)
        assert gust_shape(code, phase)[1] == pytest.approx(numeric, rel=1e-7, abs=1e-7)


def test_shapes_match_model_md():
    assert gust_shape(0, 0.5)[0] == pytest.approx(1.0)  # half-sine peaks mid-gust
    assert gust_shape(0, 0.0)[0] == pytest.approx(0.0) and gust_shape(0, 1.0)[0] == pytest.approx(0.0, abs=1e-15)
    assert gust_shape(1, 0.25)[0] == pytest.approx(1.0) and gust_shape(1, 0.75)[0] == pytest.approx(-1.0)
    assert gust_shape(2, 0.5)[0] == pytest.approx(1.0) and gust_shape(2, 0.0)[0] == pytest.approx(0.0)


def test_paper_schedule_values():
    schedule = GustSchedule.paper()
    np.testing.assert_allclose(schedule.wind(2.5 + 7.5 / 2), [-2.5, 3.75])
    np.testing.assert_allclose(schedule.wind(15 + 2.5), [1.5, -3.0])
    np.testing.assert_allclose(schedule.wind(1.0), [0.0, 0.0])
    np.testing.assert_allclose(schedule.wind(12.0), [0.0, 0.0])
    np.testing.assert_allclose(schedule.wind(30.0), [0.0, 0.0])
    # At onset the half-sine's rate is amplitude * pi / T.
    np.testing.assert_allclose(schedule.wind_rate(2.5), [-2.5 * math.pi / 7.5, 3.75 * math.pi / 7.5])


def test_gusts_add():
    first, second = Gust((1.0, 2.0), 0.0, 10.0), Gust((-0.5, 0.25), 2.0, 4.0, "one-minus-cosine")
    both = GustSchedule((first, second))
    for t in (1.0, 3.0, 4.5, 9.0):
        np.testing.assert_allclose(both.wind(t), GustSchedule((first,)).wind(t) + GustSchedule((second,)).wind(t))


def test_active_time_picks_the_side_of_a_gust_edge():
    rows, codes = GustSchedule.paper().as_arrays()
    inside = wind_and_rate(10.0, rows, codes, 9.99, 0.0, 0.0)
    outside = wind_and_rate(10.0, rows, codes, 10.01, 0.0, 0.0)
    assert inside[2] == pytest.approx(2.5 * math.pi / 7.5)  # -(-2.5) pi / T: the rate just before the end
    assert outside == (0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("shape", GUST_SHAPES)
@pytest.mark.parametrize("lag", [(33.0, 1.0), (0.4, 5.0)])
def test_the_aircraft_follows_a_gust_through_its_lag(shape, lag):
    """The closed form of the lagged response against solve_ivp of ``tau w_a' = w - w_a``, during and after."""
    schedule = GustSchedule((Gust((2.0, -3.0), 2.0, 6.0, shape),), aircraft_lag=lag)
    tau = np.array(lag)

    def rhs(t, lagged, middle):
        return (schedule.wind(t) * (schedule.gusts[0].onset <= middle <= 8.0) - lagged) / tau

    during = solve_ivp(rhs, (2.0, 8.0), [0.0, 0.0], args=(5.0,), rtol=1e-12, atol=1e-12, dense_output=True)
    after = solve_ivp(rhs, (8.0, 30.0), during.y[:, -1], args=(9.0,), rtol=1e-12, atol=1e-12, dense_output=True)
    for t in (2.0, 2.3, 5.0, 7.99):
        expected = (schedule.wind(t) - during.sol(t)) / tau
        np.testing.assert_allclose(schedule.aircraft_acceleration(t, 5.0), expected, atol=1e-9)
    for t in (8.01, 12.0, 29.0):
        expected = (0.0 - after.sol(t)) / tau
        np.testing.assert_allclose(schedule.aircraft_acceleration(t), expected, atol=1e-9)
    # Continuous at the end, and still pushing after it (the lagged wind relaxes).
    np.testing.assert_allclose(schedule.aircraft_acceleration(8.0, 7.99), schedule.aircraft_acceleration(8.0, 8.01),
                               atol=1e-12)
    assert np.abs(schedule.aircraft_acceleration(9.0)).min() > 1e-4


@pytest.mark.parametrize("code", range(len(GUST_SHAPES)))
def test_a_vanishing_lag_is_the_instant_push(code):
    for elapsed in (0.3, 2.0, 4.9):
        instant = gust_response(code, elapsed, 5.0, 0.0, 0.0)
        np.testing.assert_allclose(gust_response(code, elapsed, 5.0, 1e-5, 1e-5), instant, atol=1e-4)
        assert instant[1] == instant[2] == pytest.approx(gust_shape(code, elapsed / 5.0)[1] / 5.0)  # the wind's rate


def test_next_breakpoint():
    rows, _ = GustSchedule.paper().as_arrays()
    assert next_breakpoint(2.4, 2.6, rows) == 2.5
    assert next_breakpoint(2.5, 2.6, rows) == 2.6  # an edge at the start does not split
    assert next_breakpoint(9.95, 10.05, rows) == 10.0
    assert next_breakpoint(11.0, 12.0, rows) == 12.0


def test_bad_gusts_raise():
    with pytest.raises(ValueError, match="shape"):
        Gust((1.0, 1.0), 0.0, 1.0, "square")
    with pytest.raises(ValueError, match="duration"):
        Gust((1.0, 1.0), 0.0, 0.0)
    with pytest.raises(ValueError, match="onset"):
        Gust((1.0, 1.0), float("nan"), 1.0)
    with pytest.raises(ValueError, match="amplitude"):
        Gust((1.0, float("inf")), 0.0, 1.0)
    with pytest.raises(ValueError, match="count_range"):
        GustSampler(count_range=(3, 1))
    with pytest.raises(ValueError, match="duration_range"):
        GustSampler(duration_range=(0.0, 1.0))
    with pytest.raises(ValueError, match="slots"):
        GustSchedule.paper().as_arrays(1)


def test_sampler_is_seeded_and_respects_its_ranges():
    sampler = GustSampler()
    a = [sampler.sample(np.random.default_rng(7)) for _ in range(2)]
    assert a[0] == a[1]
    amplitudes, counts = [], []
    rng = np.random.default_rng(0)
    for _ in range(400):
        schedule = sampler.sample(rng)
        counts.append(len(schedule.gusts))
        for gust in schedule.gusts:
            amplitudes.append(gust.amplitude)
            assert 0.0 <= gust.onset <= 30.0 and 3.0 <= gust.duration <= 10.0
    amplitudes = np.abs(np.array(amplitudes))
    assert set(counts) == {0, 1, 2, 3}
    assert amplitudes.max() <= 4.0
    # The default ranges cover the paper's amplitudes (up to 3.75 m/s per component).
    assert (amplitudes[:, 0] > 2.5).any() and (amplitudes[:, 1] > 3.75).any()
