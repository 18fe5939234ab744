"""Semantic discretization L(o_t^m) of the local observation (paper Sec. IV-D).

Numerical kinematics and link state become language descriptors, vectorized over UAVs:

- neighbour zone of the nearest neighbour at distance d: *Critical* (d < d_safe),
  *Warning* (d_safe <= d <= warning_factor * d_safe), *Safe* (d > warning_factor * d_safe,
  or no neighbour inside the sensing range);
- link: *Stable* (WR >= wr_stable_mbps), *Degraded* (0 <= WR < wr_stable_mbps),
  *Hand-over* (WR < 0, the handover penalty gamma dominates);
- target distance: *Near* (<= target_near_m), *Approaching* (<= target_far_m), *Far*.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NEIGHBOUR_ZONES = ("Safe", "Warning", "Critical")
LINK_STATES = ("Stable", "Degraded", "Hand-over")
TARGET_STATES = ("Far", "Approaching", "Near")
SAFE, WARNING, CRITICAL = 0, 1, 2
STABLE, DEGRADED, HANDOVER = 0, 1, 2
FAR, APPROACHING, NEAR = 0, 1, 2


@dataclass(frozen=True)
class SemanticThresholds:
    """Thresholds of L(o): distances in metres, rates in Mbps."""

    d_safe_m: float
    warning_factor: float
    wr_stable_mbps: float
    target_near_m: float
    target_far_m: float
    sensing_range_m: float = float("inf")

    def __post_init__(self) -> None:
        if not self.d_safe_m > 0:
            raise ValueError(f"d_safe_m must be > 0, got {self.d_safe_m}")
        if not self.warning_factor > 1.0:
            raise ValueError(f"warning_factor must be > 1, got {self.warning_factor}")
        if not 0 < self.target_near_m <= self.target_far_m:
            raise ValueError(
                f"need 0 < target_near_m <= target_far_m, got {self.target_near_m}, {self.target_far_m}"
            )

    @classmethod
    def from_config(cls, cfg) -> "SemanticThresholds":
        """From the root config (``scenario.d_safe_m``, ``cognition.*``, sensing range)."""
        c = cfg.cognition
        sensing = float("inf")
        try:
            sensing = float(cfg.env.observation.sensing_range_m)
        except Exception:  # noqa: BLE001 - env config without a sensing range
            pass
        return cls(
            float(cfg.scenario.d_safe_m),
            float(c.warning_factor),
            float(c.wr_stable_mbps),
            float(c.target_near_m),
            float(c.target_far_m),
            sensing,
        )


def neighbour_zone(dist_m: np.ndarray, th: SemanticThresholds) -> np.ndarray:
    """Zone code (SAFE/WARNING/CRITICAL) per distance; NaN or inf (no neighbour) is SAFE."""
    d = np.asarray(dist_m, dtype=float)
    # warning_factor > 1: Critical implies the Warning test too, so the sum is the code
    return (d <= th.warning_factor * th.d_safe_m).view(np.int8) + (d < th.d_safe_m).view(np.int8)


def link_state(wr_mbps: np.ndarray, th: SemanticThresholds) -> np.ndarray:
    """Link code (STABLE/DEGRADED/HANDOVER) per handover-aware weighted rate WR [Mbps]."""
    wr = np.asarray(wr_mbps, dtype=float)
    code = np.full(wr.shape, DEGRADED, dtype=np.int8)
    code[wr >= th.wr_stable_mbps] = STABLE
    code[wr < 0.0] = HANDOVER
    return code


def target_state(dist_m: np.ndarray, th: SemanticThresholds) -> np.ndarray:
    """Target code (FAR/APPROACHING/NEAR) per distance to the target [m]."""
    d = np.asarray(dist_m, dtype=float)
    # target_near_m <= target_far_m: Near implies the Approaching test too, so the sum is the code
    return (d <= th.target_far_m).view(np.int8) + (d <= th.target_near_m).view(np.int8)


def nearest_neighbours(
    pos_m: np.ndarray, sensing_range_m: float = float("inf")
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest other UAV of each UAV.

    :param pos_m: positions, shape (M, 3) [m]
    :return: ``(ids (M,) int, -1 when none in range; dist_m (M,), inf when none)``
    """
    pos = np.asarray(pos_m, dtype=float)
    m = pos.shape[0]
    if m < 2:
        return np.full(m, -1, dtype=np.int64), np.full(m, np.inf)
    diff = pos[:, None, :] - pos[None, :, :]
    d = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
    np.fill_diagonal(d, np.inf)
    ids = np.argmin(d, axis=1)
    dist = d[np.arange(m), ids]
    none = ~(dist <= sensing_range_m)
    ids = np.where(none, -1, ids)
    dist = np.where(none, np.inf, dist)
    return ids.astype(np.int64), dist


@dataclass
class SemanticState:
    """L(o_t^m) for all UAVs; every array has shape (M,)."""

    neighbour_id: np.ndarray  # int, -1 when no neighbour in sensing range
    neighbour_dist_m: np.ndarray  # inf when none
    neighbour_zone: np.ndarray  # int8 code into NEIGHBOUR_ZONES
    serving: np.ndarray  # int, serving node index
    wr_mbps: np.ndarray
    link_state: np.ndarray  # int8 code into LINK_STATES
    target_dist_m: np.ndarray
    target_state: np.ndarray  # int8 code into TARGET_STATES

    @property
    def num_uavs(self) -> int:
        return int(self.neighbour_zone.shape[0])


def discretize(
    pos_m: np.ndarray,
    target_dist_m: np.ndarray,
    wr_mbps: np.ndarray,
    serving: np.ndarray,
    th: SemanticThresholds,
    nearest: tuple[np.ndarray, np.ndarray] | None = None,
) -> SemanticState:
    """L(o) of all UAVs from positions (M,3) [m], target distances (M,) [m], WR (M,) [Mbps]
    and serving node indices (M,). ``nearest = (ids (M,), dist_m (M,))`` of the nearest
    neighbour in sensing range (-1 / inf: none) when already known, else computed."""
    ids, dist = nearest if nearest is not None else nearest_neighbours(pos_m, th.sensing_range_m)
    return SemanticState(
        neighbour_id=ids,
        neighbour_dist_m=dist,
        neighbour_zone=neighbour_zone(dist, th),
        serving=np.asarray(serving, dtype=np.int64),
        wr_mbps=np.asarray(wr_mbps, dtype=float),
        link_state=link_state(wr_mbps, th),
        target_dist_m=np.asarray(target_dist_m, dtype=float),
        target_state=target_state(target_dist_m, th),
    )
