"""Scenario: the airspace, the swarm size and the missions (owned by the sim layer)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import List

from omegaconf import MISSING

from .fields import bounded


@dataclass
class ObstacleConfig:
    """An axis-aligned static box obstacle, corners in metres (world frame)."""

    min_m: List[float] = bounded(length=3)
    max_m: List[float] = bounded(length=3)


@dataclass
class ScenarioConfig:
    """How many UAVs and TBSs, where they fly, and when a flight ends."""

    num_uavs: int = bounded(ge=1, le=10000)  # M, swept (10,000: the largest swarm measured, docs/modeling/sim.md)
    num_tbs: int = bounded(ge=0, le=64)  # B, swept
    airspace_size_m: List[float] = bounded(gt=0.0, length=3)
    d_safe_m: float = bounded(gt=0.0)  # physical safety separation d_safe
    mission_layout: str = bounded(choices=["corridor", "uniform"])
    min_altitude_m: float = bounded(ge=0.0)  # lowest spawn / target altitude
    max_altitude_m: float = bounded(gt=0.0)  # highest spawn / target altitude
    min_mission_distance_m: float = bounded(ge=0.0)
    max_mission_distance_m: float = bounded(gt=0.0)
    corridor_width_m: float = bounded(gt=0.0)
    edge_margin_m: float = bounded(20.0, ge=0.0)  # spawns/targets keep this from the lateral walls
    target_radius_m: float = bounded(gt=0.0)  # within this, the target counts as reached
    t_max_s: float = bounded(gt=0.0)  # T_max: a flight is truncated after this
    obstacles: List[ObstacleConfig] = field(default_factory=list)
