"""Radio layer: path loss, noise, LoS probability, LoS chain and Rician fading statistics."""

import math

import numpy as np
import pytest

from hetnet_uav.radio.antenna import tbs_vertical_gain_dbi
from hetnet_uav.radio.channel import (
    LoSProcess,
    RicianFading,
    free_space_path_loss_db,
    los_probability,
    path_loss_db,
    thermal_noise_dbm,
)

C = 299_792_458.0


def test_fspl_2_1_ghz_over_1_km():
    expected = 20 * math.log10(4 * math.pi * 1000.0 * 2.1e9 / C)  # ~98.89 dB
    assert free_space_path_loss_db(1000.0, 2.1e9) == pytest.approx(expected, abs=1e-9)
    assert expected == pytest.approx(98.89, abs=0.01)


def test_path_loss_referenced_to_free_space_at_1_m():
    f, d = 2.1e9, 350.0
    fspl_1m = 20 * math.log10(4 * math.pi * 1.0 * f / C)
    assert path_loss_db(d, f, 2.0) == pytest.approx(20 * math.log10(4 * math.pi * d * f / C), abs=1e-9)
    assert path_loss_db(d, f, 3.5) == pytest.approx(fspl_1m + 35.0 * math.log10(d), abs=1e-9)
    assert path_loss_db(0.2, f, 3.5) == pytest.approx(fspl_1m, abs=1e-9)  # clipped at d0 = 1 m


def test_thermal_noise_over_20_mhz():
    expected = -174.0 + 10 * math.log10(20e6)  # ~ -100.99 dBm
    assert thermal_noise_dbm(20e6, -174.0) == pytest.approx(expected, abs=1e-9)
    assert expected == pytest.approx(-100.99, abs=0.01)


def test_los_probability_monotone_and_in_unit_interval():
    a, b = 9.61, 0.16
    theta = np.linspace(0.0, 90.0, 901)
    p = los_probability(theta, a, b)
    assert np.all(np.diff(p) > 0)
    assert np.all((p >= 0) & (p <= 1))
    assert los_probability(a, a, b) == pytest.approx(1 / (1 + a))  # sigmoid midpoint formula
    assert los_probability(-30.0, a, b) == pytest.approx(los_probability(30.0, a, b))  # |elevation|


def _k_from_moments(power):
    """Moment estimator: Var/E^2 = (2K+1)/(K+1)^2  =>  K = s / (1 - s), s = sqrt(1 - Var/E^2)."""
    v = power.var() / power.mean() ** 2
    s = math.sqrt(1 - v)
    return s / (1 - s)


def test_rician_unit_mean_power_and_k_15_db():
    rng = np.random.default_rng(0)
    fading = RicianFading(15.0, 0.0)
    fading.reset((400, 500), rng)  # 200,000 independent samples
    power = fading.power(np.ones((400, 500), dtype=bool))
    # std of |h|^2 is sqrt((2K+1)/(K+1)^2) ~ 0.25 -> standard error of the mean ~ 6e-4
    assert power.mean() == pytest.approx(1.0, abs=5e-3)
    # K estimate over 2e5 samples has a std ~ 0.02 dB; tolerance 0.2 dB
    assert 10 * math.log10(_k_from_moments(power)) == pytest.approx(15.0, abs=0.2)


def test_rayleigh_on_nlos_unit_mean_exponential():
    rng = np.random.default_rng(1)
    fading = RicianFading(15.0, 0.0)
    fading.reset((400, 500), rng)
    power = fading.power(np.zeros((400, 500), dtype=bool))
    assert power.mean() == pytest.approx(1.0, abs=0.01)  # exponential(1): std of the mean ~ 2e-3
    assert power.var() == pytest.approx(1.0, abs=0.03)
    assert np.mean(power < 1.0) == pytest.approx(1 - math.exp(-1), abs=0.005)


def test_fading_ar1_keeps_unit_power_and_has_lag_correlation():
    rng = np.random.default_rng(2)
    rho = 0.9
    fading = RicianFading(15.0, rho)
    fading.reset((200, 500), rng)
    for _ in range(20):
        prev = fading.scatter.copy()
        fading.advance(RicianFading.complex_normal(rng, prev.shape))
    lag1 = np.mean(fading.scatter * np.conj(prev)).real  # E[s_t s*_{t-1}] = rho for unit-variance AR(1)
    assert lag1 == pytest.approx(rho, abs=0.01)
    assert np.mean(np.abs(fading.scatter) ** 2) == pytest.approx(1.0, abs=0.01)
    assert fading.power(np.ones(prev.shape, dtype=bool)).mean() == pytest.approx(1.0, abs=5e-3)


def test_los_chain_stationary_probability_and_memory():
    rng = np.random.default_rng(3)
    p = np.full((400, 500), 0.3)
    chain = LoSProcess()
    chain.reset(p, rng)
    rho = 0.8
    for _ in range(10):
        prev = chain.los.copy()
        chain.step(p, rho, rng.random(p.shape))
    x, y = prev.astype(float), chain.los.astype(float)
    assert y.mean() == pytest.approx(0.3, abs=0.005)
    corr = np.mean((x - 0.3) * (y - 0.3)) / (0.3 * 0.7)  # lag-1 autocorrelation of the indicator
    assert corr == pytest.approx(rho, abs=0.01)
    frozen = chain.los.copy()
    chain.step(np.full(p.shape, 0.9), 1.0, rng.random(p.shape))  # rho = 1: a hovering UAV keeps its state
    assert np.array_equal(frozen, chain.los)


def test_tbs_vertical_pattern():
    g_max, tilt, bw, sla = 8.0, 6.0, 10.0, 30.0
    gain = lambda theta: tbs_vertical_gain_dbi(theta, g_max, tilt, bw, sla)  # noqa: E731
    assert gain(tilt) == pytest.approx(g_max)  # boresight
    assert gain(tilt + bw / 2) == pytest.approx(g_max - 3.0)  # 12 (1/2)^2 = 3 dB at the half-power edge
    assert gain(0.0) == pytest.approx(g_max - 12 * (6 / 10) ** 2)
    assert gain(-45.0) == pytest.approx(g_max - sla)  # UAV above the mast: side-lobe floor, -22 dBi
