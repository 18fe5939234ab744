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
target_near        3          (x_target - x) / target_near_scale_m (20 m): the last metres of the
                              approach, which ``target`` squeezes into 0.01-wide features
target_boundary    1          (distance to the target - target radius) / target_boundary_scale_m
                              (2 m), clipped to +-1 (not +-clip): the edge of the target sphere as one sign change
                              (off by default; docs/modeling/learn.md, the quick-budget hover trap)
node_rates         N          the rate the UAV would get on each node at the current loads,
                              B_c / n_c' log2(1 + SINR_c) (n_c' counting the UAV; HAPS at most
                              C_max / n_H'), / rate_scale: what SINR and load imply, in one number
neighbour_approach 2 K        per neighbour of ``neighbours`` (same order): predicted miss distance
                              d* / range in [0, 1] and time of closest approach t* / T_h in [0, 1]
                              under constant velocities over T_h = approach_horizon_s (env/approach.py);
                              1 and 0 when absent
primitive_clearance P         per motion primitive p: the smallest predicted closest approach to an
                              observed neighbour over T_h if the UAV flew p's set-point velocity and
                              the neighbours kept theirs, / (proximity reach), in [0, 1]: which
                              primitive keeps clear, one number each (1 when nothing is near)
=================  =========  =====================================================

``target_near``, ``target_boundary``, ``node_rates``, ``neighbour_approach`` and
``primitive_clearance`` come last and are filled in numpy after either path (no kernel change).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .approach import closest_approach, primitive_clearance
from .neighbours import nearest_neighbours, nearest_neighbours_compiled

GROUP_ORDER = (
    "own_state", "attitude", "target", "neighbours", "link",
    "node_measurements", "node_loads", "weights", "haps_directive", "target_near", "target_boundary",
    "node_rates", "neighbour_approach", "primitive_clearance",
)
_NUMPY_GROUPS = ("target_near", "target_boundary", "node_rates", "neighbour_approach",
                 "primitive_clearance")  # filled after either path
_KERNEL_GROUPS = GROUP_ORDER[:9]  # the compiled kernel's groups, in its order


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


def estimated_rate_mbps(sinr_db, serving, load, bandwidth_hz, haps_index: int, haps_capacity_bps: float) -> np.ndarray:
    """``(M, N)`` rate each UAV would get on each node at the current loads [Mbps]:
    ``B_c / n_c' * log2(1 + SINR_mc)`` with ``n_c'`` the node's load counting the UAV (equal
    bandwidth sharing), and on the HAPS at most ``C_max / n_H'``.

    :param sinr_db: ``(M, N)`` SINR [dB]; :param serving: ``(M,)`` serving node; :param load: ``(N,)``
        users per node; :param bandwidth_hz: ``(N,)`` or scalar [Hz]; :param haps_capacity_bps: C_max [bit/s].
    """
    sinr_db = np.asarray(sinr_db, dtype=np.float64)
    m, n = sinr_db.shape
    users = np.broadcast_to(np.asarray(load, dtype=np.float64) + 1.0, (m, n)).copy()
    users[np.arange(m), np.asarray(serving, dtype=np.int64)] -= 1.0  # its own node already counts it
    users = np.maximum(users, 1.0)
    bw = np.broadcast_to(np.asarray(bandwidth_hz, dtype=np.float64).reshape(-1), (n,))
    with np.errstate(over="ignore"):
        rate = bw[None, :] / users * np.log2(1.0 + 10.0 ** (sinr_db / 10.0))
    rate[:, haps_index] = np.minimum(rate[:, haps_index], float(haps_capacity_bps) / users[:, haps_index])
    return rate * 1e-6


def builder_from_config(cfg) -> "ObservationBuilder":
    """The observation layout of a full config without building the env (e.g. to load a model)."""
    from hetnet_uav.sim.primitives import PrimitiveTable

    sc = cfg.scenario
    return ObservationBuilder(cfg.env.observation, list(sc.airspace_size_m), int(sc.num_tbs) + 1,
                              float(sc.target_radius_m), PrimitiveTable(cfg.physics.controller).velocity_mps,
                              float(sc.d_safe_m))


class ObservationBuilder:
    """Builds ``(M, obs_dim)`` float32 observations from arrays; no per-UAV loop.

    :param obs_cfg: ``env.observation`` config node.
    :param airspace_size_m: (3,) extent [m] of the airspace ``[0, X] x [0, Y] x [0, Z]``.
    :param num_nodes: N = B + 1.
    :param target_radius_m: r_target, the radius of the target sphere (``target_boundary``).
    :param primitive_velocity_mps: ``(P, 3)`` set-point velocities of the motion primitives
        (``primitive_clearance``).
    :param d_safe_m: d_safe [m]; ``primitive_clearance`` is scaled by ``clearance_factor`` x d_safe.
    """

    def __init__(self, obs_cfg, airspace_size_m, num_nodes: int, target_radius_m: float = 10.0,
                 primitive_velocity_mps=None, d_safe_m: float = 5.0):
        self.cfg = obs_cfg
        self.size_m = np.asarray(airspace_size_m, dtype=np.float64)
        self.diag_m = float(np.linalg.norm(self.size_m))
        self.num_nodes = int(num_nodes)
        self.k = int(obs_cfg.num_neighbours)
        self.range_m = float(obs_cfg.sensing_range_m)
        self.clip = float(obs_cfg.clip)
        # plain floats: DictConfig attribute access is slow on the step path
        self.v_scale = float(obs_cfg.velocity_scale_mps)
        self.rates_scale = float(obs_cfg.rates_scale_rps)
        self.rate_scale = float(obs_cfg.rate_scale_mbps)
        self.sinr_scale = float(obs_cfg.sinr_scale_db)
        self.rsrp_offset = float(obs_cfg.rsrp_offset_dbm)
        self.rsrp_scale = float(obs_cfg.rsrp_scale_db)
        self.use_numba = bool(obs_cfg.get("use_numba", True))
        n = self.num_nodes
        widths = {
            "own_state": 6, "attitude": 7, "target": 4, "neighbours": 7 * self.k, "link": n + 1,
            "node_measurements": 2 * n, "node_loads": n, "weights": 3, "haps_directive": 3, "target_near": 3,
            "target_boundary": 1, "node_rates": n, "neighbour_approach": 2 * self.k,
            "primitive_clearance": 0 if primitive_velocity_mps is None else len(primitive_velocity_mps),
        }
        if bool(obs_cfg.get("primitive_clearance", False)) and primitive_velocity_mps is None:
            raise ValueError("env.observation.primitive_clearance needs the primitives' set-point velocities")
        self.primitive_velocity_mps = (None if primitive_velocity_mps is None
                                       else np.asarray(primitive_velocity_mps, dtype=np.float64))
        self.clearance_reach_m = float(obs_cfg.get("clearance_factor", 3.0)) * float(d_safe_m)
        self.target_near_scale = float(obs_cfg.get("target_near_scale_m", 20.0))
        self.target_boundary_scale = float(obs_cfg.get("target_boundary_scale_m", 2.0))
        self.target_radius_m = float(target_radius_m)
        self.approach_horizon_s = float(obs_cfg.get("approach_horizon_s", 2.0))
        self.slices: dict[str, slice] = {}
        start = 0
        for g in GROUP_ORDER:
            if bool(obs_cfg.get(g, False)) and widths[g] > 0:
                self.slices[g] = slice(start, start + widths[g])
                start += widths[g]
        if start == 0:
            raise ValueError("env.observation: every feature group is switched off; enable at least one")
        self.obs_dim = start
        from .kernels import build_obs_kernel

        self._kernel = build_obs_kernel if self.use_numba else None
        self._starts = np.array([self.slices[g].start if g in self.slices else -1 for g in _KERNEL_GROUPS],
                                dtype=np.int64)
        self._params = np.array([*self.size_m, self.diag_m, self.v_scale, self.rates_scale, self.range_m,
                                 self.rate_scale, self.sinr_scale, self.rsrp_offset, self.rsrp_scale, self.clip])

    @property
    def low(self) -> np.ndarray:
        return np.full(self.obs_dim, -self.clip, dtype=np.float32)

    @property
    def high(self) -> np.ndarray:
        return np.full(self.obs_dim, self.clip, dtype=np.float32)

    def build(self, x: ObservationInputs, neighbours=None, rows=None) -> np.ndarray:
        """Return o_t (M, obs_dim) float32 (compiled kernel if ``use_numba``, else numpy).

        :param neighbours: optional precomputed ``nearest_neighbours(pos_m, K' >= K, range)``
            result (its first K columns are used); searched here when None.
        :param rows: only these UAVs' rows ``(R,)``, in this order: ``(R, obs_dim)``, equal to
            ``build(x)[rows]`` (the last observation of the few flights that ended in a step).
        """
        if self._kernel is not None:
            rows = None if rows is None else np.ascontiguousarray(rows, dtype=np.int64)
            return self._fill_target_near(x, self._build_compiled(x, neighbours, rows), rows, neighbours)
        out = self.build_numpy(x, neighbours)
        return out if rows is None else out[rows]

    def set_rate_model(self, bandwidth_hz, haps_index: int, haps_capacity_bps: float) -> None:
        """Node bandwidths ``(N,)`` [Hz] and the HAPS backhaul cap [bit/s] of the ``node_rates`` group."""
        bw = np.asarray(bandwidth_hz, dtype=np.float64).reshape(-1)
        self._bandwidth_hz = np.full(self.num_nodes, float(bw[0])) if bw.size == 1 else bw
        self._haps_index = int(haps_index)
        self._haps_cap_bps = float(haps_capacity_bps)

    def node_rates_mbps(self, x: ObservationInputs) -> np.ndarray:
        """``(M, N)`` rate each UAV would get on each node at the current loads [Mbps]."""
        return estimated_rate_mbps(x.sinr_db, x.serving, x.load, self._bandwidth_hz, self._haps_index,
                                   self._haps_cap_bps)

    def _fill_target_near(self, x: ObservationInputs, out: np.ndarray, rows=None, neighbours=None) -> np.ndarray:
        """The numpy-filled columns (both paths): ``target_near`` (relative target /
        target_near_scale_m), ``target_boundary`` ((distance - target radius) /
        target_boundary_scale_m, clipped to +-1), ``node_rates`` (/ rate_scale), clipped, and
        ``neighbour_approach``. ``rows``: ``out`` holds only these UAVs' rows."""
        if not any(g in self.slices for g in _NUMPY_GROUPS):
            return out
        if "neighbour_approach" in self.slices or "primitive_clearance" in self.slices:
            self._fill_approach(x, out, rows, neighbours)
        if rows is not None:
            x = dataclasses.replace(x, pos_m=np.asarray(x.pos_m)[rows], target_m=np.asarray(x.target_m)[rows],
                                    sinr_db=np.asarray(x.sinr_db)[rows], serving=np.asarray(x.serving)[rows])
        if "target_near" in self.slices or "target_boundary" in self.slices:
            rel = np.asarray(x.target_m, dtype=np.float64) - np.asarray(x.pos_m, dtype=np.float64)
        if "target_near" in self.slices:
            out[:, self.slices["target_near"]] = np.clip(rel * (1.0 / self.target_near_scale), -self.clip, self.clip)
        if "target_boundary" in self.slices:
            edge = (np.sqrt(np.einsum("ij,ij->i", rel, rel)) - self.target_radius_m) / self.target_boundary_scale
            # +-1, not +-clip: at +5 over most of a flight it was the largest input (the small reaching test failed)
            out[:, self.slices["target_boundary"].start] = np.clip(edge, -1.0, 1.0)
        if "node_rates" in self.slices:
            if getattr(self, "_bandwidth_hz", None) is None:
                raise ValueError("env.observation.node_rates needs the node bandwidths: call set_rate_model first")
            rate = np.nan_to_num(self.node_rates_mbps(x), nan=0.0, posinf=0.0)
            out[:, self.slices["node_rates"]] = np.clip(rate * (1.0 / self.rate_scale), -self.clip, self.clip)
        return out

    def _fill_approach(self, x: ObservationInputs, out: np.ndarray, rows, neighbours) -> None:
        """``neighbour_approach`` (d* / range and t* / T_h per neighbour, interleaved (K, 2)) and
        ``primitive_clearance`` (per primitive, min_j d*_j(p) / reach, in [0, 1])."""
        k = self.k
        if neighbours is None:
            idx, _, present = nearest_neighbours(np.asarray(x.pos_m, dtype=np.float64), k, self.range_m)
        else:
            idx, present = neighbours[0][:, :k], neighbours[1][:, :k] <= self.range_m
        if "neighbour_approach" in self.slices:
            t_star, miss = closest_approach(x.pos_m, x.vel_mps, idx, present, self.approach_horizon_s, rows)
            feat = np.empty((t_star.shape[0], k, 2))
            feat[:, :, 0] = np.minimum(miss * (1.0 / self.range_m), 1.0)  # inf (absent) -> 1
            feat[:, :, 1] = t_star * (1.0 / self.approach_horizon_s)
            out[:, self.slices["neighbour_approach"]] = feat.reshape(t_star.shape[0], 2 * k)
        if "primitive_clearance" in self.slices:
            miss = primitive_clearance(x.pos_m, x.vel_mps, idx, present, self.primitive_velocity_mps,
                                       self.approach_horizon_s, rows)
            out[:, self.slices["primitive_clearance"]] = np.minimum(miss * (1.0 / self.clearance_reach_m), 1.0)

    def _build_compiled(self, x: ObservationInputs, neighbours=None, rows=None) -> np.ndarray:
        m = x.pos_m.shape[0]
        if rows is None:
            rows = np.arange(m)
        out = np.empty((rows.shape[0], self.obs_dim), dtype=np.float32)
        k = self.k
        if "neighbours" not in self.slices:
            nb_idx, nb_dist = np.empty((m, k), dtype=np.int64), np.empty((m, k))  # not read
        else:
            if neighbours is None:
                neighbours = nearest_neighbours_compiled(x.pos_m, k, self.range_m)
            nb_idx = np.ascontiguousarray(neighbours[0][:, :k], dtype=np.int64)
            nb_dist = np.ascontiguousarray(neighbours[1][:, :k], dtype=np.float64)
        f64 = np.float64
        quat = x.quat_xyzw if x.quat_xyzw is not None else np.zeros((m, 4))
        rates = x.rates_rps if x.rates_rps is not None else np.zeros((m, 3))
        load_frac = np.asarray(x.load, dtype=f64) / np.asarray(x.quota, dtype=f64)
        self._kernel(
            np.ascontiguousarray(x.pos_m, dtype=f64), np.ascontiguousarray(x.vel_mps, dtype=f64),
            np.ascontiguousarray(x.target_m, dtype=f64), np.ascontiguousarray(quat, dtype=f64),
            np.ascontiguousarray(rates, dtype=f64), np.ascontiguousarray(x.serving, dtype=np.int64),
            np.ascontiguousarray(x.wr_mbps, dtype=f64), np.ascontiguousarray(x.sinr_db, dtype=f64),
            np.ascontiguousarray(x.rsrp_dbm, dtype=f64), load_frac, np.ascontiguousarray(x.alpha, dtype=f64),
            np.ascontiguousarray(x.directive, dtype=np.int64), self._starts, k, self._params, out, nb_idx, nb_dist, rows,
        )
        return out

    def build_numpy(self, x: ObservationInputs, neighbours=None) -> np.ndarray:
        """The numpy form of :meth:`build` (reference for the compiled kernel)."""
        m = x.pos_m.shape[0]
        out = np.zeros((m, self.obs_dim), dtype=np.float32)
        s = self.slices
        vs = self.v_scale
        rows = np.arange(m)
        if "own_state" in s:
            a = s["own_state"].start
            out[:, a:a + 3] = x.pos_m * (2.0 / self.size_m) - 1.0
            out[:, a + 3:a + 6] = x.vel_mps * (1.0 / vs)
        if "attitude" in s:
            a = s["attitude"].start
            out[:, a:a + 4] = x.quat_xyzw
            out[:, a + 4:a + 7] = x.rates_rps * (1.0 / self.rates_scale)
        if "target" in s:
            a = s["target"].start
            rel = x.target_m - x.pos_m
            out[:, a:a + 3] = rel / self.size_m
            out[:, a + 3] = np.sqrt(np.einsum("ij,ij->i", rel, rel)) * (1.0 / self.diag_m)
        if "neighbours" in s:
            if neighbours is None:
                idx, _, mask = nearest_neighbours(x.pos_m, self.k, self.range_m)
            else:
                idx, mask = neighbours[0][:, :self.k], neighbours[1][:, :self.k] <= self.range_m
            j = np.where(mask, idx, rows[:, None])  # absent -> self: relative features are exactly 0
            feat = out[:, s["neighbours"]].reshape(m, self.k, 7)
            feat[:, :, 0:3] = (x.pos_m[j] - x.pos_m[:, None, :]) * (1.0 / self.range_m)
            feat[:, :, 3:6] = (x.vel_mps[j] - x.vel_mps[:, None, :]) * (1.0 / vs)
            feat[:, :, 6] = mask
            out[:, s["neighbours"]] = feat.reshape(m, 7 * self.k)
        n = self.num_nodes
        if "link" in s:
            a = s["link"].start
            out[rows, a + x.serving] = 1.0
            out[:, a + n] = x.wr_mbps * (1.0 / self.rate_scale)
        if "node_measurements" in s:
            a = s["node_measurements"].start
            out[:, a:a + n] = x.sinr_db * (1.0 / self.sinr_scale)
            out[:, a + n:a + 2 * n] = (x.rsrp_dbm - self.rsrp_offset) * (1.0 / self.rsrp_scale)
        if "node_loads" in s:
            a = s["node_loads"].start
            out[:, a:a + n] = np.asarray(x.load, dtype=np.float64) / np.asarray(x.quota, dtype=np.float64)
        if "weights" in s:
            a = s["weights"].start
            out[:, a:a + 3] = x.alpha
        if "haps_directive" in s:
            a = s["haps_directive"].start
            out[rows, a + x.directive] = 1.0
        np.clip(out, -self.clip, self.clip, out=out)
        if not np.isfinite(out).all():  # e.g. -inf dB SINR of an unreachable node
            np.nan_to_num(out, copy=False, nan=0.0, posinf=self.clip, neginf=-self.clip)
        return self._fill_target_near(x, out, neighbours=neighbours)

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
            "target_near": ["tx_near", "ty_near", "tz_near"],
            "target_boundary": ["target_edge"],
            "node_rates": [f"rate_{c}" for c in range(n)],
            "neighbour_approach": [f"nb{i}_{f}" for i in range(k) for f in ("miss", "t_cpa")],
            "primitive_clearance": [f"clear_p{p}" for p in range(self.slices["primitive_clearance"].stop
                                                                  - self.slices["primitive_clearance"].start)]
            if "primitive_clearance" in self.slices else [],
        }
        return [nm for g in self.slices for nm in names[g]]
