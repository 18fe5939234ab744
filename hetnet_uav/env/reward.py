"""Reward vector r_t^m = [R_tran, WR, rho_crash * crash], the weights alpha and the HAPS reward."""

from __future__ import annotations

import numpy as np

from .approach import approach_danger

CRASH_CAUSES = ("separation", "ground", "out_of_bounds", "obstacle", "flipped")
OBJECTIVES = ("transport", "weighted_rate", "crash")


def project_to_simplex(alpha) -> np.ndarray:
    """Normalize non-negative weights by their sum (C5). Table I: {1.0, 0.1, 0.2} -> {0.769, 0.077, 0.154}."""
    a = np.asarray(alpha, dtype=np.float64)
    if np.any(a < 0) or not np.all(np.isfinite(a)):
        raise ValueError(f"alpha={a.tolist()} must be finite and >= 0")
    total = a.sum(axis=-1, keepdims=True)
    if np.any(total <= 0):
        raise ValueError(f"alpha={a.tolist()} must have a positive sum")
    return a / total


def check_simplex(alpha, name: str = "alpha", atol: float = 1e-6) -> np.ndarray:
    """Raise ``ValueError`` unless every row of ``alpha (..., 3)`` is on the simplex Δ^3."""
    a = np.asarray(alpha, dtype=np.float64)
    if a.shape[-1] != 3:
        raise ValueError(f"{name} must have 3 weights per UAV, got shape {a.shape}")
    if not np.all(np.isfinite(a)) or np.any(a < -atol) or np.any(np.abs(a.sum(axis=-1) - 1.0) > atol):
        raise ValueError(f"{name}={a.tolist()} must lie on the simplex (each >= 0, summing to 1; constraint C5)")
    return np.clip(a, 0.0, None)


def scalarize(reward_vec: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """α_m · r_vec,m for every UAV: ``(M, 3), (M, 3) -> (M,)``."""
    return np.einsum("ij,ij->i", np.asarray(reward_vec, dtype=np.float64), np.asarray(alpha, dtype=np.float64))


class RewardModel:
    """The per-UAV reward vector and the HAPS reward (paper Sec. III-C).

    :param reward_cfg: ``env.reward`` config node.
    """

    def __init__(self, reward_cfg):
        self.energy_penalty = float(reward_cfg.energy_penalty)  # lambda
        self.distance_scale_m = float(reward_cfg.distance_scale_m)  # d_scale
        self.crash_penalty = float(reward_cfg.crash_penalty)  # rho_crash
        self.wr_scale_mbps = float(reward_cfg.wr_scale_mbps)
        self.progress_weight = float(reward_cfg.get("progress_weight", 0.0))
        self.progress_scale_m = float(reward_cfg.get("progress_scale_m", 1.0))
        self.arrival_reward = float(reward_cfg.get("arrival_reward", 0.0))
        self.proximity_penalty = float(reward_cfg.get("proximity_penalty", 0.0))  # <= 0
        self.proximity_range_factor = float(reward_cfg.get("proximity_range_factor", 3.0))
        self.proximity_horizon_s = float(reward_cfg.get("proximity_horizon_s", 0.0))
        self.approach_penalty = float(reward_cfg.get("approach_penalty", 0.0))  # <= 0
        self.approach_horizon_s = float(reward_cfg.get("approach_horizon_s", 2.0))
        self.approach_closing_only = bool(reward_cfg.get("approach_closing_only", True))
        self.eta = tuple(float(e) for e in reward_cfg.haps_eta)  # eta_1, eta_2
        causes = [str(c) for c in reward_cfg.crash_causes]
        unknown = sorted(set(causes) - set(CRASH_CAUSES))
        if unknown:
            raise ValueError(f"env.reward.crash_causes: unknown {unknown}; allowed: {list(CRASH_CAUSES)}")
        self.crash_causes = tuple(causes)
        alpha = np.asarray(list(reward_cfg.alpha), dtype=np.float64)
        if bool(reward_cfg.normalize_alpha):
            alpha = project_to_simplex(alpha)
        else:
            alpha = check_simplex(alpha, "env.reward.alpha (normalize_alpha=false)")
        self.default_alpha = alpha

    def transport(self, dist_to_target_m: np.ndarray, a_mot: np.ndarray, prev_dist_m: np.ndarray | None = None,
                  at_target: np.ndarray | None = None) -> np.ndarray:
        """R_tran per UAV, ``(M,), (M, 4) -> (M,)``:

        ``exp(-d / d_scale) - λ ‖a_mot‖²`` (paper eq. 7, d = ‖x - x_target‖ in m), plus, when
        configured, progress shaping ``w_p (d_prev - d) / progress_scale_m`` (≈ 1 per step at
        cruise speed towards the target; a potential difference, so it leaves the optimal policy
        unchanged up to the discount) and ``arrival_reward`` for every step inside the target
        radius (a reason to stay there).
        """
        d = np.asarray(dist_to_target_m)
        energy = np.einsum("ij,ij->i", a_mot, a_mot)
        r = np.exp(-d / self.distance_scale_m) - self.energy_penalty * energy
        if self.progress_weight and prev_dist_m is not None:
            r = r + self.progress_weight * (np.asarray(prev_dist_m) - d) / self.progress_scale_m
        if self.arrival_reward and at_target is not None:
            r = r + self.arrival_reward * np.asarray(at_target, dtype=np.float64)
        return r

    def crash_flags(self, causes: dict[str, np.ndarray]) -> np.ndarray:
        """1.0 where any of the configured crash causes fired, ``{cause: (M,) bool} -> (M,)``."""
        first = next(iter(causes.values()))
        flag = np.zeros(np.shape(first), dtype=bool)
        for c in self.crash_causes:
            if c in causes:
                flag |= np.asarray(causes[c], dtype=bool)
        return flag.astype(np.float64)

    def proximity(self, nearest_dist_m: np.ndarray, d_safe_m: float) -> np.ndarray:
        """Depth into the paper's Warning zone, ``(1 - d / (f d_safe))+`` in [0, 1], ``(M,) -> (M,)``.

        d is the distance to the nearest other UAV [m], f = ``proximity_range_factor`` (3: the
        Warning zone d_safe <= d <= 3 d_safe of Sec. V; 2/3 at d = d_safe, 0 beyond 3 d_safe).
        """
        reach = self.proximity_range_factor * float(d_safe_m)
        return np.clip(1.0 - np.asarray(nearest_dist_m, dtype=np.float64) / reach, 0.0, 1.0)

    def approach_proximity(self, t_star_s: np.ndarray, miss_m: np.ndarray, d_safe_m: float) -> np.ndarray:
        """Danger of the predicted closest approach, ``(M, K), (M, K) -> (M,)`` in [0, 1]:
        ``max_j (1 - d*_j / (f d_safe))+ (1 - t*_j / T_h)`` with T_h = ``proximity_horizon_s``
        (env/approach.py). A neighbour at its closest now (t* = 0) counts as in :meth:`proximity`;
        one on a collision course 1 s ahead of T_h = 2 s counts half.
        """
        return approach_danger(t_star_s, miss_m, self.proximity_range_factor * float(d_safe_m),
                               self.proximity_horizon_s)

    def approach(self, t_star_s: np.ndarray, miss_m: np.ndarray, d_safe_m: float) -> np.ndarray:
        """Danger of the chosen primitive's predicted closest approach, ``(M, K), (M, K) -> (M,)``:
        ``max_j (1 - d*_j / (f d_safe))+ (1 - t*_j / T_h)`` over the neighbours it closes on
        (t* > 0; all with ``approach_closing_only=false``), T_h = ``approach_horizon_s``. Holding
        still or moving apart costs nothing here (the Warning-zone term prices being near).
        """
        miss = np.asarray(miss_m, dtype=np.float64)
        if self.approach_closing_only:
            miss = np.where(np.asarray(t_star_s) > 0.0, miss, np.inf)
        return approach_danger(t_star_s, miss, self.proximity_range_factor * float(d_safe_m), self.approach_horizon_s)

    def vector(self, r_tran: np.ndarray, wr_mbps: np.ndarray, crash: np.ndarray,
               proximity: np.ndarray | None = None, approach: np.ndarray | None = None) -> np.ndarray:
        """r_vec = [R_tran, WR / wr_scale, rho_crash * crash + rho_prox * proximity], ``(M, 3)`` float32.

        The third objective is safety (the prompt's "Safety"): the crash penalty, plus a graded
        penalty ``proximity_penalty`` x depth into the Warning zone when configured.
        """
        out = np.empty((np.shape(r_tran)[0], 3), dtype=np.float32)
        out[:, 0] = r_tran
        out[:, 1] = np.asarray(wr_mbps) / self.wr_scale_mbps
        safety = self.crash_penalty * np.asarray(crash)
        if self.proximity_penalty and proximity is not None:
            safety = safety + self.proximity_penalty * np.asarray(proximity)
        if self.approach_penalty and approach is not None:
            safety = safety + self.approach_penalty * np.asarray(approach)
        out[:, 2] = safety + 0.0  # no -0.0
        return out

    def haps_reward(self, rate_bps: np.ndarray, load: np.ndarray, quota: np.ndarray) -> float:
        """R_T^HAPS = η1 Σ_m R_m [Mbps] - η2 Σ_c max(0, n_c - Q_c)."""
        overload = np.maximum(np.asarray(load) - quota, 0).sum()
        return float(self.eta[0] * np.asarray(rate_bps).sum() * 1e-6 - self.eta[1] * overload)
