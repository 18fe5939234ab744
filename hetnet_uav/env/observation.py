"""The local observation o_t^m (paper eq. 6) as a fixed-size normalized float32 vector.

Feature groups (each switchable by ``env.observation.<group>``), in this order:

=================  =========  =====================================================
group              width      content (each divided by its scale, clipped to ±clip)
=================  =========  =====================================================
own_state          6          position 2x/X - 1 per axis, velocity / v_scale
attitude           7          quaternion [x, y, z, w], body rates / rates_scale
target             4          (x_target - x) / airspace size, distance / diagonal
neighbours         7 K        K nearest UAVs within the sensing range, nearest first:
                              relative position / range, relative velocity / v_scale,
                              mask (1 = present); zeros when absent
link               N + 1      serving node one-hot, WR / rate_scale
node_measurements  2 N        SINR_dB / sinr_scale, (RSRP_dBm - offset) / rsrp_scale
node_loads         N          n_c / Q_c
weights            3          alpha (on the simplex)
haps_directive     3          one-hot of the directive (Idle, Offload, Recall) of the zone
=================  =========  =====================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GROUP_ORDER = (
    "own_state", "attitude", "target", "neighbours", "link",
    "node_measurements", "node_loads", "weights", "haps_directive",
)


@dataclass
class ObservationInputs:
    """Everything the builder reads; arrays over M UAVs and N nodes.

    pos_m, vel_mps, target_m: (M, 3); quat_xyzw (M, 4); rates_rps (M, 3);
    serving (M,) int; wr_mbps (M,); sinr_db, rsrp_dbm (M, N); load, quota (N,);
    alpha (M, 3); directive (M,) int (the directive of the UAV's zone).
    """

    pos_m: np.ndarray
    vel_mps: np.ndarray
    target_m: np.ndarray
    serving: np.ndarray
    wr_mbps: np.ndarray
    sinr_db: np.ndarray
    rsrp_dbm: np.ndarray
    load: np.ndarray
    quota: np.ndarray
    alpha: np.ndarray
    directive: np.ndarray
    quat_xyzw: np.ndarray | None = None
    rates_rps: np.ndarray | None = None


def nearest_neighbours(pos_m: np.ndarray, k: int, sensing_range_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The K nearest other UAVs of every UAV, vectorized over the (M, M) distance matrix.

    :param pos_m: (M, 3) positions [m].
    :param k: K, neighbours per UAV.
    :param sensing_range_m: neighbours farther than this are masked out.
    :return: ``idx (M, K)`` int (index of the neighbour, -1 if none), ``dist_m (M, K)``
        (inf if none), ``mask (M, K)`` bool (within range), nearest first.
    """
    m = pos_m.shape[0]
    idx = np.full((m, k), -1, dtype=np.int64)
    dist = np.full((m, k), np.inf)
    kk = min(k, m - 1)
    if kk <= 0:
        return idx, dist, np.zeros((m, k), dtype=bool)
    diff = pos_m[None, :, :] - pos_m[:, None, :]
    d = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
    np.fill_diagonal(d, np.inf)
    if kk < m - 1:
        part = np.argpartition(d, kk - 1, axis=1)[:, :kk]
        pd = np.take_along_axis(d, part, axis=1)
        order = np.argsort(pd, axis=1, kind="stable")
        near = np.take_along_axis(part, order, axis=1)
    else:
        near = np.argsort(d, axis=1, kind="stable")[:, :kk]
    idx[:, :kk] = near
    dist[:, :kk] = np.take_along_axis(d, near, axis=1)
    mask = dist <= sensing_range_m
    return idx, dist, mask


class ObservationBuilder:
    """Builds ``(M, obs_dim)`` float32 observations from arrays; no per-UAV loop.

    :param obs_cfg: ``env.observation`` config node.
    :param airspace_size_m: (3,) extent [m] of the airspace ``[0, X] x [0, Y] x [0, Z]``.
    :param num_nodes: N = B + 1.
    """

    def __init__(self, obs_cfg, airspace_size_m, num_nodes: int):
        self.cfg = obs_cfg
        self.size_m = np.asarray(airspace_size_m, dtype=np.float64)
        self.diag_m = float(np.linalg.norm(self.size_m))
        self.num_nodes = int(num_nodes)
        self.k = int(obs_cfg.num_neighbours)
        self.range_m = float(obs_cfg.sensing_range_m)
        self.clip = float(obs_cfg.clip)
        n = self.num_nodes
        widths = {
            "own_state": 6, "attitude": 7, "target": 4, "neighbours": 7 * self.k, "link": n + 1,
            "node_measurements": 2 * n, "node_loads": n, "weights": 3, "haps_directive": 3,
        }
        self.slices: dict[str, slice] = {}
        start = 0
        for g in GROUP_ORDER:
            if bool(getattr(obs_cfg, g)) and widths[g] > 0:
                self.slices[g] = slice(start, start + widths[g])
                start += widths[g]
        if start == 0:
            raise ValueError("env.observation: every feature group is switched off; enable at least one")
        self.obs_dim = start

    @property
    def low(self) -> np.ndarray:
        return np.full(self.obs_dim, -self.clip, dtype=np.float32)

    @property
    def high(self) -> np.ndarray:
        return np.full(self.obs_dim, self.clip, dtype=np.float32)

    def build(self, x: ObservationInputs, neighbours=None) -> np.ndarray:
        """Return o_t (M, obs_dim) float32.

        :param neighbours: optional precomputed ``nearest_neighbours(...)`` result.
        """
        c = self.cfg
        m = x.pos_m.shape[0]
        out = np.zeros((m, self.obs_dim), dtype=np.float64)
        s = self.slices
        vs = float(c.velocity_scale_mps)
        if "own_state" in s:
            o = out[:, s["own_state"]]
            o[:, 0:3] = 2.0 * x.pos_m / self.size_m - 1.0
            o[:, 3:6] = x.vel_mps / vs
        if "attitude" in s:
            o = out[:, s["attitude"]]
            o[:, 0:4] = x.quat_xyzw
            o[:, 4:7] = x.rates_rps / float(c.rates_scale_rps)
        if "target" in s:
            o = out[:, s["target"]]
            rel = x.target_m - x.pos_m
            o[:, 0:3] = rel / self.size_m
            o[:, 3] = np.sqrt(np.einsum("ij,ij->i", rel, rel)) / self.diag_m
        if "neighbours" in s:
            idx, _, mask = neighbours if neighbours is not None else nearest_neighbours(x.pos_m, self.k, self.range_m)
            j = np.where(mask, idx, 0)
            rel_p = (x.pos_m[j] - x.pos_m[:, None, :]) / self.range_m
            rel_v = (x.vel_mps[j] - x.vel_mps[:, None, :]) / vs
            feat = np.concatenate([rel_p, rel_v, np.ones((m, self.k, 1))], axis=2)
            feat *= mask[:, :, None]
            out[:, s["neighbours"]] = feat.reshape(m, 7 * self.k)
        n = self.num_nodes
        if "link" in s:
            o = out[:, s["link"]]
            o[np.arange(m), x.serving] = 1.0
            o[:, n] = x.wr_mbps / float(c.rate_scale_mbps)
        if "node_measurements" in s:
            o = out[:, s["node_measurements"]]
            o[:, :n] = x.sinr_db / float(c.sinr_scale_db)
            o[:, n:] = (x.rsrp_dbm - float(c.rsrp_offset_dbm)) / float(c.rsrp_scale_db)
        if "node_loads" in s:
            out[:, s["node_loads"]] = (np.asarray(x.load, dtype=np.float64) / np.asarray(x.quota, dtype=np.float64))[None, :]
        if "weights" in s:
            out[:, s["weights"]] = x.alpha
        if "haps_directive" in s:
            o = out[:, s["haps_directive"]]
            o[np.arange(m), x.directive] = 1.0
        np.nan_to_num(out, copy=False, nan=0.0, posinf=self.clip, neginf=-self.clip)
        np.clip(out, -self.clip, self.clip, out=out)
        return out.astype(np.float32)

    def feature_names(self) -> list[str]:
        """One name per column, for debugging and docs."""
        n, k = self.num_nodes, self.k
        names: dict[str, list[str]] = {
            "own_state": ["x", "y", "z", "vx", "vy", "vz"],
            "attitude": ["qx", "qy", "qz", "qw", "p", "q", "r"],
            "target": ["tx_rel", "ty_rel", "tz_rel", "t_dist"],
            "neighbours": [f"nb{i}_{f}" for i in range(k) for f in ("x", "y", "z", "vx", "vy", "vz", "mask")],
            "link": [f"serving_{c}" for c in range(n)] + ["wr"],
            "node_measurements": [f"sinr_{c}" for c in range(n)] + [f"rsrp_{c}" for c in range(n)],
            "node_loads": [f"load_{c}" for c in range(n)],
            "weights": ["alpha_1", "alpha_2", "alpha_3"],
            "haps_directive": ["dir_idle", "dir_offload", "dir_recall"],
        }
        return [nm for g in self.slices for nm in names[g]]
