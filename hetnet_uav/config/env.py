"""The H-MO-POMDP environment (owned by the env layer)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import List

from .fields import bounded


@dataclass
class ObservationConfig:
    """Feature groups of the local observation o_t^m (switchable for ablations)."""

    sensing_range_m: float = bounded(gt=0.0)
    num_neighbours: int = bounded(ge=0, le=64)
    own_state: bool = True
    target: bool = True
    neighbours: bool = True
    link: bool = True  # serving node one-hot and WR
    node_measurements: bool = True  # per-node SINR and load
    weights: bool = True  # current alpha
    haps_directive: bool = True


@dataclass
class RewardConfig:
    """Per-UAV reward vector [R_tran, WR, crash] and the HAPS reward."""

    energy_penalty: float = bounded(ge=0.0)  # lambda
    distance_scale_m: float = bounded(gt=0.0)  # d_scale in exp(-||x - x_target|| / d_scale)
    crash_penalty: float = bounded(le=0.0)  # rho_crash
    alpha: List[float] = bounded(ge=0.0, length=3)
    normalize_alpha: bool = True  # project Table I's alpha onto the simplex (C5)
    wr_scale_mbps: float = bounded(gt=0.0)  # WR is divided by this inside the reward vector
    haps_eta: List[float] = bounded(ge=0.0, length=2)


@dataclass
class EnvConfig:
    """Composition of sim + radio into the multi-agent environment."""

    observation: ObservationConfig = field(default_factory=ObservationConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    zones: str = bounded(choices=["tbs_voronoi", "grid"])
