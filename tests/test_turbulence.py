"""Dryden turbulence: MIL-HDBK-1797's parameters, the realization's statistics and spectrum, the env's arguments."""
import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import quad
from scipy.signal import welch

import towcable_env  # noqa: F401  (registers the ids)
from towcable_env.turbulence import FOOT, KNOT, DrydenParameters, dryden_parameters, dryden_psd, sample_turbulence


def test_low_altitude_formulas():
    h_ft = 500.0
    p = dryden_parameters(h_ft * FOOT, "moderate")
    factor = 0.177 + 0.000823 * h_ft
    assert p.sigma_w == pytest.approx(0.1 * 30.0 * KNOT, rel=1e-12)
    assert p.sigma_u == pytest.approx(p.sigma_w / factor**0.4, rel=1e-12)
    assert p.length_w == pytest.approx(h_ft * FOOT, rel=1e-12)
    assert p.length_u == pytest.approx(h_ft / factor**1.2 * FOOT, rel=1e-12)


def test_high_altitude_table_and_the_blend_between():
    # 3750 ft and 7500 ft are rows of the table: moderate 10.6 and 10.1 ft/s, L = 1750 ft.
    for altitude_ft, sigma_ft_s in ((3750.0, 10.6), (7500.0, 10.1), (5625.0, 10.35)):
        p = dryden_parameters(altitude_ft * FOOT, "moderate")
        assert p.sigma_u == p.sigma_w == pytest.approx(sigma_ft_s * FOOT, rel=1e-12)
        assert p.length_u == p.length_w == pytest.approx(1750.0 * FOOT, rel=1e-12)
    # Halfway between 1000 ft (low-altitude formulas) and 2000 ft (the table): the mean of the two.
    low, high = dryden_parameters(1000.0 * FOOT, "severe"), dryden_parameters(2000.0 * FOOT, "severe")
    middle = dryden_parameters(1500.0 * FOOT, "severe")
    assert middle.sigma_w == pytest.approx(0.5 * (low.sigma_w + high.sigma_w), rel=1e-12)
    assert middle.length_u == pytest.approx(0.5 * (low.length_u + high.length_u), rel=1e-12)
    assert low.sigma_w == pytest.approx(4.5 * KNOT, rel=1e-12) and low.length_w == pytest.approx(1000 * FOOT)
    assert [dryden_parameters(1500.0, level).sigma_w for level in ("light", "moderate", "severe")] == sorted(
        dryden_parameters(1500.0, level).sigma_w for level in ("light", "moderate", "severe"))


def test_psd_integrates_to_the_variance():
    p = dryden_parameters(1500.0, "moderate")
    for j in range(2):
        total = quad(lambda w: dryden_psd(w, p)[j], 0.0, np.inf, limit=200)[0]
        assert total == pytest.approx([p.sigma_u, p.sigma_w][j] ** 2, rel=1e-6)


def test_long_realizations_match_the_dryden_spectrum_and_sigmas():
    """Eight 4096 s realizations, seed 0: Welch's estimate within 10 % of Dryden's power in each band
    (reached 5 %), the sample standard deviations within 3 % of the sigmas (reached 1 %)."""
    p = dryden_parameters(1500.0, "moderate")
    rng = np.random.default_rng(0)
    rate, duration = 4.0, 4096.0
    times = np.arange(0.0, duration, 1.0 / rate)
    spectra, samples = [], []
    for _ in range(8):
        realization = sample_turbulence(rng, p, duration)
        values = np.array([realization.wind(t) for t in times])
        samples.append(values)
        frequencies, spectrum = welch(values.T, fs=rate, nperseg=int(1024 * rate), axis=-1)
        spectra.append(spectrum)
    spectrum = np.mean(spectra, axis=0)
    step = frequencies[1] - frequencies[0]
    for low, high in ((0.005, 0.01), (0.01, 0.03), (0.03, 0.1), (0.1, 0.3), (0.3, 0.6)):  # Hz
        band = (frequencies >= low) & (frequencies < high)
        for j in range(2):
            expected = quad(lambda w: dryden_psd(w, p)[j], 2 * np.pi * low, 2 * np.pi * high)[0]
            assert spectrum[j][band].sum() * step == pytest.approx(expected, rel=0.10), (j, low, high)
    sigmas = np.std(np.concatenate(samples), axis=0)
    np.testing.assert_allclose(sigmas, [p.sigma_u, p.sigma_w], rtol=0.03)


def test_interpolant_is_c1_and_its_rate_is_its_derivative():
    realization = sample_turbulence(np.random.default_rng(1), dryden_parameters(1500.0, "severe"), 20.0)
    knots = realization.knots
    for t in (0.0, 0.25, 3.0, 7.6, 12.5):  # knots and between
        before = realization.wind_and_rate(t - 1e-9) if t > 0 else None
        after = realization.wind_and_rate(t + 1e-9)
        if before is not None:
            np.testing.assert_allclose(before, after, atol=1e-6)  # value and rate continuous
        inside, h = t + 0.01, 1e-6
        numeric = (realization.wind(inside + h)
                   - realization.wind(inside - h)) / (2 * h)
        np.testing.assert_allclose(realization.wind_rate(inside), numeric, atol=1e-6)
    np.testing.assert_allclose(realization.wind(2.5), knots[10], atol=1e-15)


def test_same_seed_same_turbulence_single_and_vector():
    env = gym.make("CableRendezvous-v0", turbulence="moderate")
    envs = gym.make_vec("CableRendezvous-v0", num_envs=2, vectorization_mode="vector_entry_point",
                        turbulence="moderate")
    env.reset(seed=11)
    envs.reset(seed=10)
    np.testing.assert_array_equal(env.unwrapped.scenario.turbulence.knots, envs.unwrapped.scenarios[1].turbulence.knots)
    again = gym.make("CableRendezvous-v0", turbulence="moderate")
    again.reset(seed=11)
    np.testing.assert_array_equal(again.unwrapped.scenario.turbulence.knots, env.unwrapped.scenario.turbulence.knots)
    other = gym.make("CableRendezvous-v0", turbulence="moderate")
    other.reset(seed=12)
    assert not np.array_equal(other.unwrapped.scenario.turbulence.knots, env.unwrapped.scenario.turbulence.knots)


def test_turbulence_off_leaves_the_scenarios_as_they_were():
    plain, calm = gym.make("CableRendezvous-v0"), gym.make("CableRendezvous-v0", turbulence=None)
    plain.reset(seed=5)
    calm.reset(seed=5)
    assert plain.unwrapped.scenario.gusts == calm.unwrapped.scenario.gusts
    assert calm.unwrapped.scenario.turbulence is None
    # The turbulence is drawn last: the same seed with it draws the same gusts and physics.
    turbulent = gym.make("CableRendezvous-v0", turbulence="severe", randomize_physics=True)
    physical = gym.make("CableRendezvous-v0", randomize_physics=True)
    turbulent.reset(seed=5)
    physical.reset(seed=5)
    assert turbulent.unwrapped.scenario.gusts == physical.unwrapped.scenario.gusts
    assert turbulent.unwrapped.scenario.params == physical.unwrapped.scenario.params
    assert len(turbulent.unwrapped.scenario.gusts.gusts) > 0  # seed 5 has gusts to compare


def test_explicit_sigmas_and_registered_ladder():
    env = gym.make("CableRendezvous-v0", turbulence={"sigma_u": 1.0, "sigma_w": 0.5, "length_w": 300.0})
    env.reset(seed=0)
    p = env.unwrapped.scenario.turbulence.parameters
    assert (p.sigma_u, p.sigma_w, p.length_w) == (1.0, 0.5, 300.0)
    assert p.length_u == pytest.approx(1750 * FOOT)  # moderate's, not given
    sigmas = []
    for env_id in ("CableRendezvousLightTurbulence-v0", "CableRendezvousTurbulent-v0",
                   "CableRendezvousSevereTurbulence-v0"):
        env = gym.make(env_id)
        env.reset(seed=0)
        assert env.unwrapped.config.gusts == "random"
        sigmas.append(env.unwrapped.scenario.turbulence.parameters.sigma_w)
    assert sigmas == sorted(sigmas) and sigmas[1] == pytest.approx(dryden_parameters(1500.0, "moderate").sigma_w)


@pytest.mark.parametrize("turbulence, match", [
    ("hurricane", "turbulence level must be one of"),
    (3, "turbulence must be None, one of"),
    ({"sigma": 1.0}, "unknown keys"),
    ({"sigma_u": -1.0}, "sigma_u"),
    ({"length_w": 0.0}, "length_w"),
    ({"sigma_w": float("nan")}, "sigma_w"),
])
def test_bad_turbulence_arguments_raise(turbulence, match):
    with pytest.raises(ValueError, match=match):
        gym.make("CableRendezvous-v0", turbulence=turbulence)


def test_parameters_validate():
    with pytest.raises(ValueError, match="airspeed"):
        DrydenParameters(1.0, 1.0, 100.0, 100.0, airspeed=0.0)
    with pytest.raises(ValueError, match="altitude"):
        dryden_parameters(-5.0, "light")


def test_clairvoyant_refuses_a_turbulent_scenario():
    from baselines.clairvoyant import clairvoyant_optimum

    env = gym.make("CableRendezvousTurbulent-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not turbulence"):
        clairvoyant_optimum(env.unwrapped.scenario)
