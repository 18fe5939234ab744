"""The HAPS level: directives per zone, their effect on association, meta-observation.

Directives (``apply_haps_directive``), each persisting until replaced:

- ``0 Idle``: no override for UAVs in the zone.
- ``1 Offload``: a TBS c is *congested* when n_c >= K_c = floor(f_off * Q_c)
  (``env.haps.offload_load_fraction``). UAVs in the zone may not request a congested TBS
  they are not already on. If n_c > K_c, the n_c - K_c UAVs of the zone on c with the
  weakest SINR to c are moved (forced) to the best-SINR node that still has room
  (n < Q, not congested, not c) -- a neighbouring TBS or the HAPS; the HAPS if none has room.
- ``2 Recall``: let h be the zone's home TBS and R_h = floor(f_rec * Q_h) - n_h its room
  (``env.haps.recall_load_fraction``). While R_h > 0, the R_h zone UAVs on the HAPS with the strongest SINR to h are moved to h.
  UAVs of the zone may not request the HAPS while Recall lasts, even once h is full
  (UAVs already on the HAPS may stay). No-op for a zone without a home TBS (B = 0).

The override is recomputed every control step from the previous step's association and
loads, and handed to the radio model (``ITNTN.set_override``), whose admission has the
last word. A UAV may always stay on its current node.
"""

from __future__ import annotations

import numpy as np

IDLE, OFFLOAD, RECALL = 0, 1, 2
DIRECTIVE_NAMES = ("Idle", "Offload", "Recall")


def _rank_within_group(group: np.ndarray, key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Order of items sorted by (group, key) and each item's rank inside its group."""
    order = np.lexsort((key, group))
    g = group[order]
    first = np.searchsorted(g, g, side="left")
    return order, np.arange(g.size) - first


class HapsDirectives:
    """Holds the directive of every zone and turns it into an association override.

    :param num_zones: Z.
    :param zone_tbs: (Z,) home TBS per zone (-1: none).
    :param num_nodes: N = B + 1; the HAPS is node ``N - 1``.
    :param quota: (N,) Q_c.
    :param haps_cfg: ``env.haps`` config node.
    """

    def __init__(self, num_zones: int, zone_tbs: np.ndarray, num_nodes: int, quota: np.ndarray, haps_cfg):
        self.num_zones = int(num_zones)
        self.zone_tbs = np.asarray(zone_tbs, dtype=np.int64)
        self.num_nodes = int(num_nodes)
        self.haps_index = self.num_nodes - 1
        self.quota = np.asarray(quota, dtype=np.int64)
        self.keep = np.floor(float(haps_cfg.offload_load_fraction) * self.quota).astype(np.int64)
        self.fill = np.floor(float(haps_cfg.recall_load_fraction) * self.quota).astype(np.int64)
        self.directives = np.zeros(self.num_zones, dtype=np.int64)
        self.active = False  # any zone not Idle

    def set(self, directives) -> None:
        """Set the directive of every zone, ``(Z,)`` ints in {0 Idle, 1 Offload, 2 Recall}."""
        d = np.asarray(directives)
        if d.shape != (self.num_zones,):
            raise ValueError(f"directives must have shape ({self.num_zones},) (one per zone), got {d.shape}")
        if d.dtype.kind not in "iu" or d.min() < 0 or d.max() > 2:
            raise ValueError(f"directives={d.tolist()} must be ints in {{0 Idle, 1 Offload, 2 Recall}}")
        self.directives = d.astype(np.int64).copy()
        self.active = bool(np.any(self.directives != IDLE))

    def reset(self) -> None:
        self.directives[:] = IDLE
        self.active = False

    def override(self, zone_of_uav: np.ndarray, serving: np.ndarray, load: np.ndarray,
                 sinr_db: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``forced (M,) int (-1 = none)`` and ``forbidden (M, N) bool`` for the radio model.

        :param zone_of_uav: (M,) zone ids; serving (M,) current node; load (N,) n_c;
            sinr_db (M, N) last measured SINR.
        """
        m, n, h = serving.shape[0], self.num_nodes, self.haps_index
        forced = np.full(m, -1, dtype=np.int64)
        forbidden = np.zeros((m, n), dtype=bool)
        d_uav = self.directives[zone_of_uav]
        load = np.asarray(load, dtype=np.int64)
        is_tbs = np.arange(n) != h
        rows = np.arange(m)

        off = d_uav == OFFLOAD
        if off.any():
            congested = is_tbs & (load >= self.keep)
            forbidden |= off[:, None] & congested[None, :]
            cand = np.flatnonzero(off & is_tbs[serving] & (load[serving] > self.keep[serving]))
            if cand.size:
                s = serving[cand]
                order, rank = _rank_within_group(s, sinr_db[cand, s])  # weakest first
                movers = cand[order][rank < (load - self.keep)[s[order]]]
                room = (load < self.quota) & ~congested
                score = np.where(room[None, :], sinr_db[movers], -np.inf)
                score[np.arange(movers.size), serving[movers]] = -np.inf
                dest = np.argmax(score, axis=1)
                dest[~np.isfinite(score[np.arange(movers.size), dest])] = h
                forced[movers] = dest

        rec = d_uav == RECALL
        if rec.any():
            home = self.zone_tbs[zone_of_uav]
            hc = np.maximum(home, 0)
            room = np.where(home >= 0, self.fill[hc] - load[hc], 0)
            open_ = rec & (room > 0)
            # Recall bars the HAPS to the zone's UAVs whether or not its TBS has room left:
            # lifting the bar once the TBS is full lets a UAV that was just recalled request
            # the HAPS again, and the next step recalls it again (ping-pong, a handover a step).
            forbidden[rec & (home >= 0), h] = True
            cand = np.flatnonzero(open_ & (serving == h))
            if cand.size:
                g = home[cand]
                order, rank = _rank_within_group(g, -sinr_db[cand, g])  # strongest first
                movers = cand[order][rank < room[cand[order]]]
                forced[movers] = home[movers]

        forbidden[rows, serving] = False  # staying is always allowed
        has = forced >= 0
        forbidden[rows[has], forced[has]] = False
        return forced, forbidden


def meta_observation(*, node_names, load, quota, haps_backhaul_bps, haps_capacity_bps, throughput_bps,
                     zone_of_uav, serving, num_zones, zone_names, zone_tbs, directives) -> dict:
    """The global meta-observation o_T^HAPS as a dict, plus a flat float32 ``vector``.

    ``vector`` = [n_c / Q_c (N), backhaul used / C_max (1), UAVs per zone / M (Z),
    directive one-hot (3 Z)].
    """
    load = np.asarray(load, dtype=np.int64)
    quota = np.asarray(quota, dtype=np.int64)
    n = load.shape[0]
    m = int(np.asarray(serving).shape[0])
    zone_node = np.zeros((num_zones, n), dtype=np.int64)
    np.add.at(zone_node, (zone_of_uav, serving), 1)
    counts = zone_node.sum(axis=1)
    backhaul_fraction = float(haps_backhaul_bps) / float(haps_capacity_bps)
    onehot = np.zeros((num_zones, 3), dtype=np.float32)
    onehot[np.arange(num_zones), directives] = 1.0
    vector = np.concatenate([
        (load / quota).astype(np.float32), np.array([backhaul_fraction], dtype=np.float32),
        (counts / max(m, 1)).astype(np.float32), onehot.reshape(-1),
    ])
    return {
        "node_names": list(node_names),
        "load": load,
        "quota": quota,
        "load_fraction": load / quota,
        "overload": np.maximum(0, load - quota),
        "haps_backhaul_bps": float(haps_backhaul_bps),
        "haps_capacity_bps": float(haps_capacity_bps),
        "haps_backhaul_fraction": backhaul_fraction,
        "throughput_bps": float(throughput_bps),
        "num_uavs": m,
        "zone_names": list(zone_names),
        "zone_tbs": np.asarray(zone_tbs),
        "uavs_per_zone": counts,
        "zone_node_load": zone_node,
        "directives": np.asarray(directives).copy(),
        "directive_names": [DIRECTIVE_NAMES[int(d)] for d in directives],
        "vector": vector,
    }
