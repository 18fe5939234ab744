"""The H-MO-POMDP environment (owned by the env layer)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import List

from .fields import bounded


@dataclass
class ObservationConfig:
    """Feature groups of the local observation o_t^m (switchable for ablations) and their scales.

    Every feature is divided by its scale and clipped to ``[-clip, clip]`` so the vector
    stays inside the observation Box.
    """

    sensing_range_m: float = bounded(gt=0.0)
    num_neighbours: int = bounded(ge=0, le=64)
    own_state: bool = True  # own position (airspace-normalized) and velocity
    attitude: bool = False  # own quaternion and body rates (useful with rpm_pattern primitives)
    target: bool = True  # target relative to own position
    neighbours: bool = True  # K nearest within sensing range: relative pos, vel, mask
    link: bool = True  # serving node one-hot and WR
    node_measurements: bool = True  # per-node SINR and RSRP (what the UE measures)
    node_loads: bool = True  # per-node load n_c / Q_c (what the network broadcasts)
    weights: bool = True  # current alpha
    haps_directive: bool = True  # one-hot of the directive for the UAV's zone
    target_near: bool = True  # target relative position / target_near_scale_m, clipped (the approach)
    target_near_scale_m: float = bounded(20.0, gt=0.0)
    target_boundary: bool = False  # (distance to target - target radius) / target_boundary_scale_m, clipped
    target_boundary_scale_m: float = bounded(2.0, gt=0.0)
    node_rates: bool = False  # per-node rate at the current loads (B / n' log2(1 + SINR), HAPS capped) / rate_scale
    neighbour_approach: bool = False  # per neighbour: predicted miss distance / range, time of closest approach / T_h
    approach_horizon_s: float = bounded(2.0, gt=0.0, le=10.0)  # T_h of neighbour_approach, primitive_clearance [s]
    primitive_clearance: bool = False  # per primitive: predicted closest approach to a neighbour / (f d_safe)
    clearance_factor: float = bounded(3.0, gt=0.0, le=20.0)  # f: primitive_clearance saturates at f x d_safe
    velocity_scale_mps: float = bounded(20.0, gt=0.0)
    rate_scale_mbps: float = bounded(50.0, gt=0.0)  # WR feature scale
    sinr_scale_db: float = bounded(30.0, gt=0.0)
    rsrp_offset_dbm: float = bounded(-90.0)
    rsrp_scale_db: float = bounded(30.0, gt=0.0)
    rates_scale_rps: float = bounded(10.0, gt=0.0)
    clip: float = bounded(5.0, gt=0.0)
    use_numba: bool = True  # compiled observation kernel (same numbers as the numpy path)


@dataclass
class RewardConfig:
    """Per-UAV reward vector [R_tran, WR, crash] and the HAPS reward."""

    energy_penalty: float = bounded(ge=0.0)  # lambda
    distance_scale_m: float = bounded(gt=0.0)  # d_scale in exp(-||x - x_target|| / d_scale)
    crash_penalty: float = bounded(le=0.0)  # rho_crash
    crash_causes: List[str] = field(
        default_factory=lambda: ["separation", "ground", "out_of_bounds", "obstacle", "flipped"]
    )  # which flight-ending causes carry rho_crash
    alpha: List[float] = bounded(ge=0.0, length=3)
    normalize_alpha: bool = True  # project Table I's alpha onto the simplex (C5)
    wr_scale_mbps: float = bounded(gt=0.0)  # WR is divided by this inside the reward vector
    progress_weight: float = bounded(0.0, ge=0.0)  # w_p of the progress shaping (d_prev - d) / progress_scale_m
    progress_scale_m: float = bounded(1.0, gt=0.0)  # distance per step that earns w_p [m]
    arrival_reward: float = bounded(0.0, ge=0.0)  # added to R_tran for every step inside the target radius
    proximity_penalty: float = bounded(0.0, le=0.0)  # safety objective: x depth into the Warning zone per step
    proximity_range_factor: float = bounded(3.0, gt=0.0)  # Warning zone reaches this x d_safe (paper: 3)
    proximity_horizon_s: float = bounded(0.0, ge=0.0, le=10.0)  # > 0: depth of the predicted closest approach over this [s]
    approach_penalty: float = bounded(0.0, le=0.0)  # safety objective: x danger of the chosen primitive's closest approach
    approach_horizon_s: float = bounded(2.0, gt=0.0, le=10.0)  # T_h of approach_penalty [s]
    approach_closing_only: bool = True  # approach_penalty only for neighbours the primitive closes on (t* > 0)
    haps_eta: List[float] = bounded(ge=0.0, length=2)


@dataclass
class HapsDirectiveConfig:
    """How Offload / Recall act on association (see docs/modeling/env.md)."""

    offload_load_fraction: float = bounded(0.8, gt=0.0, le=1.0)  # Offload keeps n_c <= floor(f * Q_c)
    recall_load_fraction: float = bounded(1.0, gt=0.0, le=1.0)  # Recall fills the zone TBS up to floor(f * Q_c)


@dataclass
class EnvConfig:
    """Composition of sim + radio into the multi-agent environment."""

    observation: ObservationConfig = field(default_factory=ObservationConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    haps: HapsDirectiveConfig = field(default_factory=HapsDirectiveConfig)
    zones: str = bounded(choices=["tbs_voronoi", "grid"])
    zone_grid: List[int] = bounded(default_factory=lambda: [2, 2], ge=1, length=2)  # zones=grid: cells in x, y
