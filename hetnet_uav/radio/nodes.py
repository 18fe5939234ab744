"""Where the ITNTN nodes are: B terrestrial base stations (TBSs) and one HAPS (last node)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np


@dataclass(frozen=True)
class NodeSet:
    """Per-node constants, all shaped ``(N,)`` (or ``(N, 3)``), ``N = B + 1``, HAPS last.

    :param pos_m: node antenna positions (x, y, z) [m], ``(N, 3)``
    :param names: ``TBS-1 … TBS-B, HAPS``
    :param is_haps: True for the HAPS (only the last node)
    :param carrier_hz: carrier frequency [Hz]
    :param bandwidth_hz: node bandwidth B_c [Hz]
    :param tx_power_dbm: transmit power P_c [dBm]
    :param quota: association quota Q_c [UAVs]
    """

    pos_m: np.ndarray
    names: tuple
    is_haps: np.ndarray
    carrier_hz: np.ndarray
    bandwidth_hz: np.ndarray
    tx_power_dbm: np.ndarray
    quota: np.ndarray

    @property
    def num_nodes(self) -> int:
        return len(self.names)

    @property
    def haps_index(self) -> int:
        return self.num_nodes - 1


def tbs_positions_m(layout: str, num_tbs: int, airspace_size_m: Sequence[float], mast_height_m: float,
                    rng: np.random.Generator | None = None, ring_radius_fraction: float = 0.6) -> np.ndarray:
    """TBS mast-top positions over the ground area ``[0, X] x [0, Y]``.

    - ``grid``: ``ceil(sqrt(B))`` columns; each row's TBSs centred in equal cells
      (B = 4 on 1000 x 1000 m gives (250, 250), (750, 250), (250, 750), (750, 750)).
    - ``ring``: B TBSs evenly on a circle around the area centre, radius
      ``ring_radius_fraction * min(X, Y) / 2``, the first one due east.
    - ``random``: uniform over the area, drawn from ``rng`` (seeded by the caller).

    :return: ``(B, 3)`` positions [m]; ``(0, 3)`` when ``num_tbs == 0``.
    """
    if num_tbs < 0:
        raise ValueError(f"num_tbs must be >= 0, got {num_tbs}")
    size_x, size_y = float(airspace_size_m[0]), float(airspace_size_m[1])
    if num_tbs == 0:
        return np.zeros((0, 3))
    if layout == "grid":
        cols = math.ceil(math.sqrt(num_tbs))
        rows = math.ceil(num_tbs / cols)
        xy = []
        for r in range(rows):  # construction only, not the step path
            in_row = min(cols, num_tbs - r * cols)
            y = (r + 0.5) * size_y / rows
            xy += [((i + 0.5) * size_x / in_row, y) for i in range(in_row)]
        xy = np.asarray(xy)
    elif layout == "ring":
        if not 0.0 < ring_radius_fraction <= 1.0:
            raise ValueError(f"ring_radius_fraction must be in (0, 1], got {ring_radius_fraction}")
        radius = ring_radius_fraction * min(size_x, size_y) / 2.0
        phi = 2.0 * np.pi * np.arange(num_tbs) / num_tbs
        xy = np.stack([size_x / 2 + radius * np.cos(phi), size_y / 2 + radius * np.sin(phi)], axis=1)
        if num_tbs == 1:
            xy = np.array([[size_x / 2, size_y / 2]])
    elif layout == "random":
        if rng is None:
            raise ValueError("layout 'random' needs a numpy Generator (rng)")
        xy = rng.uniform([0.0, 0.0], [size_x, size_y], size=(num_tbs, 2))
    else:
        raise ValueError(f"radio.tbs.layout={layout!r} is not allowed; allowed: 'grid', 'ring', 'random'")
    return np.column_stack([xy, np.full(num_tbs, float(mast_height_m))])


def build_nodes(radio_cfg, airspace_size_m: Sequence[float], num_tbs: int,
                rng: np.random.Generator | None = None) -> NodeSet:
    """All N = B + 1 nodes from the radio config; the HAPS sits above the area centre.

    :param radio_cfg: the ``radio`` config node
    :param airspace_size_m: ``(X, Y, Z)`` [m] (``scenario.airspace_size_m``)
    :param num_tbs: B (``scenario.num_tbs``), any B >= 0
    :param rng: used by the ``random`` layout only
    """
    tbs, haps = radio_cfg.tbs, radio_cfg.haps
    tbs_pos = tbs_positions_m(str(tbs.layout), int(num_tbs), airspace_size_m, float(tbs.mast_height_m), rng,
                              float(tbs.ring_radius_fraction))
    haps_pos = np.array([[float(airspace_size_m[0]) / 2, float(airspace_size_m[1]) / 2, float(haps.altitude_m)]])
    b = int(num_tbs)

    def per_node(tbs_value, haps_value, dtype=float):
        return np.array([tbs_value] * b + [haps_value], dtype=dtype)

    return NodeSet(
        pos_m=np.vstack([tbs_pos, haps_pos]),
        names=tuple([f"TBS-{i + 1}" for i in range(b)] + ["HAPS"]),
        is_haps=np.array([False] * b + [True]),
        carrier_hz=per_node(float(tbs.carrier_hz), float(haps.carrier_hz)),
        bandwidth_hz=per_node(float(tbs.bandwidth_hz), float(haps.bandwidth_hz)),
        tx_power_dbm=per_node(float(tbs.tx_power_dbm), float(haps.tx_power_dbm)),
        quota=per_node(int(tbs.quota), int(haps.quota), dtype=np.int64),
    )
