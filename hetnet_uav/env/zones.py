"""HAPS zones: the spatial units a HAPS directive is issued for.

``tbs_voronoi`` (default): zone c is the horizontal Voronoi cell of TBS c (its service area
on the ground plane); with B = 0 the whole airspace is one zone. ``grid``: a gx x gy grid
of equal cells over the airspace. Every zone has a *home TBS* (its own TBS for
``tbs_voronoi``, the TBS nearest the cell centre for ``grid``; -1 when B = 0) that Recall
returns UAVs to.
"""

from __future__ import annotations

import numpy as np


class ZoneMap:
    """Maps UAV positions to zone ids.

    :param mode: ``"tbs_voronoi"`` or ``"grid"``.
    :param tbs_pos_m: (B, 3) TBS positions [m] (B may be 0).
    :param airspace_size_m: (3,) airspace extent [m].
    :param grid: (gx, gy) cells for ``mode="grid"``.
    """

    def __init__(self, mode: str, tbs_pos_m: np.ndarray, airspace_size_m, grid=(2, 2)):
        if mode not in ("tbs_voronoi", "grid"):
            raise ValueError(f"env.zones={mode!r}; allowed: 'tbs_voronoi', 'grid'")
        self.mode = mode
        self.tbs_xy_m = np.asarray(tbs_pos_m, dtype=np.float64).reshape(-1, 3)[:, :2]
        self.size_m = np.asarray(airspace_size_m, dtype=np.float64)
        b = self.tbs_xy_m.shape[0]
        if mode == "tbs_voronoi":
            self.num_zones = max(b, 1)
            self.zone_tbs = np.arange(b, dtype=np.int64) if b else np.array([-1], dtype=np.int64)
            self.zone_names = [f"TBS-{c + 1} area" for c in range(b)] if b else ["whole airspace"]
        else:
            gx, gy = (int(g) for g in grid)
            if gx < 1 or gy < 1:
                raise ValueError(f"env.zone_grid={list(grid)} must be >= 1 per axis")
            self.grid = (gx, gy)
            self.num_zones = gx * gy
            iy, ix = np.divmod(np.arange(self.num_zones), gx)
            centre = np.stack([(ix + 0.5) * self.size_m[0] / gx, (iy + 0.5) * self.size_m[1] / gy], axis=1)
            if b:
                d2 = ((centre[:, None, :] - self.tbs_xy_m[None, :, :]) ** 2).sum(-1)
                self.zone_tbs = np.argmin(d2, axis=1).astype(np.int64)
            else:
                self.zone_tbs = np.full(self.num_zones, -1, dtype=np.int64)
            self.zone_names = [f"cell ({i % gx},{i // gx})" for i in range(self.num_zones)]

    def zone_of(self, pos_m: np.ndarray) -> np.ndarray:
        """Zone id (M,) int of every UAV position (M, 3)."""
        pos = np.asarray(pos_m, dtype=np.float64)
        m = pos.shape[0]
        if self.mode == "tbs_voronoi":
            if self.tbs_xy_m.shape[0] == 0:
                return np.zeros(m, dtype=np.int64)
            dx = pos[:, 0:1] - self.tbs_xy_m[:, 0]
            dy = pos[:, 1:2] - self.tbs_xy_m[:, 1]
            return np.argmin(dx * dx + dy * dy, axis=1)
        gx, gy = self.grid
        ix = np.clip((pos[:, 0] / self.size_m[0] * gx).astype(np.int64), 0, gx - 1)
        iy = np.clip((pos[:, 1] / self.size_m[1] * gy).astype(np.int64), 0, gy - 1)
        return iy * gx + ix

    def counts(self, zone_of_uav: np.ndarray) -> np.ndarray:
        """UAVs per zone (Z,)."""
        return np.bincount(zone_of_uav, minlength=self.num_zones)
