"""Large-scale path loss, LoS probability, and Rician/Rayleigh small-scale fading.

All functions are vectorized over any array shape (the step path uses ``(M, N)``).
"""

from __future__ import annotations

import numpy as np

SPEED_OF_LIGHT_MPS = 299_792_458.0
REFERENCE_DISTANCE_M = 1.0  # path loss is referenced to free space at 1 m


def free_space_path_loss_db(distance_m, carrier_hz) -> np.ndarray:
    """Friis free-space path loss ``20 log10(4 pi d f / c)`` [dB]."""
    return 20.0 * np.log10(4.0 * np.pi * np.asarray(distance_m, dtype=float) * np.asarray(carrier_hz) / SPEED_OF_LIGHT_MPS)


def path_loss_db(distance_m, carrier_hz, eta) -> np.ndarray:
    """Log-distance path loss referenced to free space at d0 = 1 m [dB].

    ``PL(d) = FSPL(d0, f) + 10 eta log10(d / d0)``, ``d`` clipped to >= d0. With ``eta = 2``
    (eta_LoS) this is exactly free space; eta_NLoS = 3.5 adds urban clutter loss.
    """
    d = np.maximum(np.asarray(distance_m, dtype=float), REFERENCE_DISTANCE_M)
    return free_space_path_loss_db(REFERENCE_DISTANCE_M, carrier_hz) + 10.0 * np.asarray(eta) * np.log10(d / REFERENCE_DISTANCE_M)


def thermal_noise_dbm(bandwidth_hz, noise_psd_dbm_hz: float = -174.0) -> np.ndarray:
    """Noise power ``N_0 B_c`` [dBm] = N_0 [dBm/Hz] + 10 log10(B_c [Hz])."""
    return noise_psd_dbm_hz + 10.0 * np.log10(np.asarray(bandwidth_hz, dtype=float))


def los_probability(elevation_deg, a: float, b: float) -> np.ndarray:
    """Al-Hourani, Kandeepan & Lardner (IEEE WCL 2014) elevation-angle LoS probability.

    ``P_LoS(theta) = 1 / (1 + a exp(-b (theta - a)))``, ``theta`` the link's elevation angle
    [deg] (absolute value used), ``a, b`` environment constants (urban: 9.61, 0.16).
    Monotone increasing in theta, within (0, 1).
    """
    theta = np.abs(np.asarray(elevation_deg, dtype=float))
    return 1.0 / (1.0 + a * np.exp(-b * (theta - a)))


def los_correlation(step_distance_m, decorrelation_m: float) -> np.ndarray:
    """Per-step LoS-state correlation ``exp(-|dx| / d_corr)`` (Gudmundson-style), ``(M,)``."""
    return np.exp(-np.asarray(step_distance_m, dtype=float) / decorrelation_m)


class LoSProcess:
    """Per-link LoS/NLoS state: a two-state Markov chain with stationary law Bernoulli(P_LoS).

    From LoS the link turns NLoS with probability ``(1 - p)(1 - rho)``, from NLoS it turns
    LoS with ``p (1 - rho)``: the stationary probability is ``p`` and the lag-1
    autocorrelation ``rho``. ``rho = 1`` freezes the state (a hovering UAV), ``rho = 0``
    redraws it every step.
    """

    def __init__(self) -> None:
        self.los: np.ndarray | None = None  # (M, N) bool

    def reset(self, p_los: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Draw every link's state from Bernoulli(p_los) and return it (``(M, N)`` bool)."""
        self.los = rng.random(p_los.shape) < p_los
        return self.los

    def reset_rows(self, idx: np.ndarray, p_los_rows: np.ndarray, rng: np.random.Generator) -> None:
        """Fresh states for the UAVs ``idx`` (respawned); ``p_los_rows`` is ``(k, N)``."""
        self.los[idx] = rng.random(p_los_rows.shape) < p_los_rows

    def step(self, p_los: np.ndarray, rho: np.ndarray, uniform: np.ndarray) -> np.ndarray:
        """Advance one control step.

        :param p_los: LoS probability at the new positions, ``(M, N)``
        :param rho: correlation per UAV, ``(M, 1)`` (or scalar)
        :param uniform: U(0, 1) draws, ``(M, N)``
        :return: the new state ``(M, N)`` bool
        """
        flip_prob = np.where(self.los, 1.0 - p_los, p_los) * (1.0 - rho)
        self.los = self.los ^ (uniform < flip_prob)
        return self.los


class RicianFading:
    """Unit-mean-power small-scale fading with Gauss-Markov (AR(1)) memory across steps.

    The complex gain is ``h = sqrt(K / (K + 1)) + sqrt(1 / (K + 1)) s``, with the scattered
    part ``s ~ CN(0, 1)`` evolving as ``s_t = rho s_{t-1} + sqrt(1 - rho^2) w_t`` (stationary,
    unit variance). LoS links use K = ``rician_k_db``; NLoS links K = 0 (Rayleigh). The
    power gain ``|h|^2`` has mean 1 in both cases.

    :param rician_k_db: Rician K on LoS links [dB]
    :param correlation: AR(1) coefficient rho per control step, in [0, 1)
    """

    def __init__(self, rician_k_db: float, correlation: float) -> None:
        if not 0.0 <= correlation < 1.0:
            raise ValueError(f"fading correlation must be in [0, 1), got {correlation}")
        k = 10.0 ** (rician_k_db / 10.0)
        self.los_amplitude = float(np.sqrt(k / (k + 1.0)))
        self.los_scatter = float(np.sqrt(1.0 / (k + 1.0)))
        self.rho = float(correlation)
        self.innovation = float(np.sqrt(1.0 - correlation ** 2))
        self.scatter: np.ndarray | None = None  # (M, N) complex, CN(0, 1)

    @staticmethod
    def complex_normal(rng: np.random.Generator, shape) -> np.ndarray:
        """``CN(0, 1)`` samples of the given shape."""
        return RicianFading.to_complex(rng.standard_normal((*shape, 2)))

    @staticmethod
    def to_complex(normals: np.ndarray) -> np.ndarray:
        """``CN(0, 1)`` from real N(0, 1) pairs on the last axis (``(..., 2)`` -> ``(...)``)."""
        return np.ascontiguousarray(normals).view(np.complex128)[..., 0] * np.sqrt(0.5)

    def reset(self, shape, rng: np.random.Generator) -> None:
        self.scatter = self.complex_normal(rng, shape)

    def reset_rows(self, idx: np.ndarray, rng: np.random.Generator) -> None:
        self.scatter[idx] = self.complex_normal(rng, (len(idx), self.scatter.shape[1]))

    def advance(self, innovation: np.ndarray) -> None:
        """One AR(1) step with the ``CN(0, 1)`` draws ``innovation`` (shape of the state)."""
        self.scatter = self.rho * self.scatter + self.innovation * innovation

    def power(self, los: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """Power gain ``|h|^2`` for the current scatter state, ``(M, N)`` (LoS: Rician, NLoS: Rayleigh);
        ``(k, N)`` of the UAVs ``rows`` if given (``los`` then holds those rows)."""
        s = self.scatter if rows is None else self.scatter[rows]
        re = np.where(los, self.los_amplitude + self.los_scatter * s.real, s.real)
        im = np.where(los, self.los_scatter * s.imag, s.imag)
        return re * re + im * im
