"""The ITNTN: association (C3), admission (Q_c), handover (I_HO, WR), SINR, rates, HAPS backhaul.

One :class:`ITNTN` holds the nodes, the per-link channel state (LoS chain, fading) and the
association of every UAV. Everything in the step path is vectorized over the ``(M, N)``
UAV x node matrix (N = B + 1, HAPS last); there is no per-UAV or per-pair Python loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import kernels
from .antenna import tbs_vertical_gain_dbi
from .channel import (
    REFERENCE_DISTANCE_M,
    LoSProcess,
    RicianFading,
    free_space_path_loss_db,
    los_correlation,
    thermal_noise_dbm,
)
from .nodes import NodeSet, build_nodes

_DB_TO_NEPER = np.log(10.0) / 10.0  # 10^(x/10) = exp(x * _DB_TO_NEPER)


@dataclass
class LinkState:
    """Per-UAV link state after one step (fresh arrays every step; safe to keep).

    :param serving: serving node per UAV, ``(M,)`` int (C3: exactly one each)
    :param handover: I_HO, True where the serving node changed this step, ``(M,)``
    :param refused: a request for another node was not granted this step, ``(M,)``
    :param sinr_db: SINR of every UAV-node pair as if served by it (eq. 1), ``(M, N)`` [dB]
    :param rsrp_dbm: large-scale received power (no fast fading), ``(M, N)`` [dBm]
    :param rate_bps: achieved rate R (eq. 2) after bandwidth sharing, handover outage
        and the HAPS backhaul cap, ``(M,)`` [bit/s]
    :param wr_mbps: handover-aware rate WR = R - gamma I_HO (eq. 3), ``(M,)`` [Mbit/s]
    :param load: n_c, UAVs associated with each node, ``(N,)``
    :param overload: max(0, n_c - Q_c), ``(N,)``
    :param haps_backhaul_bps: sum of HAPS users' rates after the cap (<= C_max^HAPS) [bit/s]
    :param haps_demand_bps: the same sum before the cap [bit/s]
    :param throughput_bps: sum of all UAVs' rates [bit/s]
    """

    serving: np.ndarray
    handover: np.ndarray
    refused: np.ndarray
    sinr_db: np.ndarray
    rsrp_dbm: np.ndarray
    rate_bps: np.ndarray
    wr_mbps: np.ndarray
    load: np.ndarray
    overload: np.ndarray
    haps_backhaul_bps: float
    haps_demand_bps: float
    throughput_bps: float


@dataclass
class RadioCounters:
    """Running counts since :meth:`ITNTN.reset` (per-UAV rows cleared by ``reset_uavs``).

    Per UAV ``(M,)``: ``uav_steps``, ``uav_handovers``, ``uav_refused``.
    Per node ``(N,)``: ``node_handovers_in``, ``node_handovers_out``, ``node_refused``
    (requests into the node not granted), ``node_overload_steps`` (steps with n_c > Q_c),
    ``node_overload_uav_steps`` (sum over steps of max(0, n_c - Q_c)).
    """

    uav_steps: np.ndarray
    uav_handovers: np.ndarray
    uav_refused: np.ndarray
    node_handovers_in: np.ndarray
    node_handovers_out: np.ndarray
    node_refused: np.ndarray
    node_overload_steps: np.ndarray
    node_overload_uav_steps: np.ndarray

    @classmethod
    def zeros(cls, num_uavs: int, num_nodes: int) -> "RadioCounters":
        u = lambda: np.zeros(num_uavs, dtype=np.int64)  # noqa: E731
        n = lambda: np.zeros(num_nodes, dtype=np.int64)  # noqa: E731
        return cls(u(), u(), u(), n(), n(), n(), n(), n())

    def clear_uavs(self, idx: np.ndarray) -> None:
        for arr in (self.uav_steps, self.uav_handovers, self.uav_refused):
            arr[idx] = 0


class ITNTN:
    """The integrated terrestrial / non-terrestrial network seen by M UAVs.

    :param radio_cfg: the ``radio`` config node (``conf/radio/itntn.yaml``)
    :param scenario_cfg: the ``scenario`` node; uses ``num_uavs`` (M), ``num_tbs`` (B) and
        ``airspace_size_m`` (X, Y, Z) [m]
    :param dt_s: control period [s] (handover interruption time is counted in it)
    :param seed: seeds the random TBS layout and the channel (LoS chain, fading)
    """

    def __init__(self, radio_cfg, scenario_cfg, dt_s: float, seed: int = 0) -> None:
        if not dt_s > 0:
            raise ValueError(f"dt_s must be > 0, got {dt_s}")
        self.dt_s = float(dt_s)
        self.num_uavs = int(scenario_cfg.num_uavs)
        self.airspace_size_m = np.array([float(v) for v in scenario_cfg.airspace_size_m])
        layout_seed, channel_seed = np.random.SeedSequence(seed).spawn(2)
        self.rng = np.random.default_rng(channel_seed)
        self.nodes: NodeSet = build_nodes(radio_cfg, self.airspace_size_m, int(scenario_cfg.num_tbs),
                                          np.random.default_rng(layout_seed))
        n = self.nodes.num_nodes
        self.num_nodes, self.haps_index = n, n - 1
        self.node_pos_m = self.nodes.pos_m
        self.node_names = self.nodes.names
        self.quota = self.nodes.quota
        self.bandwidth_hz = self.nodes.bandwidth_hz

        tbs, haps, ch = radio_cfg.tbs, radio_cfg.haps, radio_cfg.channel
        self._tbs_pattern = (float(tbs.peak_gain_dbi), float(tbs.downtilt_deg),
                             float(tbs.vertical_beamwidth_deg), float(tbs.side_lobe_level_db))
        self._haps_gain_dbi = float(haps.antenna_gain_dbi)
        self.haps_capacity_bps = float(haps.capacity_bps)
        # per-node constant part of the link budget: P_c - FSPL(1 m, f_c)  [dB]
        self._tx_minus_ref_db = self.nodes.tx_power_dbm - free_space_path_loss_db(REFERENCE_DISTANCE_M,
                                                                                   self.nodes.carrier_hz)
        self._noise_mw = 10.0 ** (thermal_noise_dbm(self.bandwidth_hz, float(ch.noise_psd_dbm_hz)) / 10.0)
        self._eta_los, self._eta_nlos = float(ch.eta_los), float(ch.eta_nlos)
        self._los_model = str(ch.los_model)
        self._los_a, self._los_b = float(ch.los_a), float(ch.los_b)
        self._los_dcorr_m = float(ch.los_decorrelation_m)
        self._fading_on = bool(ch.fading)
        self._los = LoSProcess()
        self._fading = RicianFading(float(ch.rician_k_db), float(ch.fading_correlation))

        # W[c', c] = 1 if node c' interferes with a UAV served by c (same tier, or any tier)
        tier = self.nodes.is_haps
        same_tier = tier[:, None] == tier[None, :]
        w = same_tier if not bool(radio_cfg.cross_tier_interference) else np.ones((n, n), bool)
        self._interferers = (w & ~np.eye(n, dtype=bool)).astype(float)
        self._interference_from = str(radio_cfg.interference_from)
        self._equal_share = str(radio_cfg.bandwidth_sharing) == "equal"
        self._hard_admission = str(radio_cfg.admission) == "hard"
        self._attach_rsrp = str(radio_cfg.get("initial_attach", "rsrp_with_room")) == "rsrp_with_room"
        self.handover_penalty_mbps = float(radio_cfg.handover_penalty_mbps)
        self.handover_interruption_s = float(radio_cfg.handover_interruption_s)
        self._clip_positions = str(radio_cfg.out_of_airspace) == "clip"
        self._use_numba = bool(radio_cfg.use_numba)
        if self._use_numba:
            self._tbs_pattern_arr = np.array(self._tbs_pattern)
            self._no_normals = np.zeros((1, 1, 2))
            self._no_forbidden = np.zeros((1, 1), dtype=bool)

        m = self.num_uavs
        self._arange = np.arange(m)
        self.serving = np.full(m, self.haps_index, dtype=np.int64)
        self.counters = RadioCounters.zeros(m, n)
        self.forced: np.ndarray | None = None
        self.forbidden: np.ndarray | None = None
        self.last: LinkState | None = None
        self._prev_pos_m: np.ndarray | None = None
        self._rsrp_dbm: np.ndarray | None = None  # (M, N) of the latest channel state [dBm]
        self._rx_mw: np.ndarray | None = None  # (M, N) faded received power [mW]
        self._outage_left_s = np.zeros(m)  # handover interruption still to come [s]
        self._outage_frac = np.zeros(m)  # share of the current step in outage
        self._all_rows = np.ones(m, dtype=bool)
        self._se_cache = None  # (sinr_db (M, N), se (M,) [bit/s/Hz], transmitting (N,)) of the last evaluation

    # ------------------------------------------------------------------ public API
    def reset(self, pos_m, seed: int | None = None) -> LinkState:
        """Fresh channel, every UAV on its best-SINR node (hard admission: within quotas
        while any node has room), counters cleared, no handover.

        :param pos_m: UAV positions ``(M, 3)`` [m]
        :param seed: if given, reseeds the channel generator
        """
        pos = self._check_positions(pos_m)
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        p_los, base_db, dist_db = self._geometry(pos)
        self._los.reset(p_los, self.rng)
        self._fading.reset(p_los.shape, self.rng)
        rsrp, rx_mw = self._received(base_db, dist_db)
        self._rsrp_dbm, self._rx_mw = rsrp, rx_mw  # reset_uavs reuses the unmoved rows
        self.serving = self._best_nodes(rx_mw, np.zeros(self.num_nodes, dtype=np.int64), rsrp)
        self.counters = RadioCounters.zeros(self.num_uavs, self.num_nodes)
        self._outage_left_s = np.zeros(self.num_uavs)
        self._outage_frac = np.zeros(self.num_uavs)
        self._prev_pos_m = pos.copy()
        none = np.zeros(self.num_uavs, dtype=bool)
        self.last = self._evaluate(rsrp, rx_mw, none, none.copy())
        return self.last

    def step(self, pos_m, requested) -> LinkState:
        """One control step: channel update, admission and handover, SINR, rates.

        :param pos_m: UAV positions ``(M, 3)`` [m]
        :param requested: requested serving node per UAV ``(M,)`` int in ``[0, N)``;
            ``-1`` keeps the current node. A request for another node is a handover if
            admitted (see :meth:`set_override` and ``radio.admission``).
        """
        if self.last is None:
            raise RuntimeError("ITNTN.step() called before reset()")
        if self._use_numba:
            pos, req = self._fast_checks(pos_m, requested)
        else:
            pos, req = self._check_positions(pos_m), self._check_requests(requested)
        m, n = self.num_uavs, self.num_nodes
        uniform = self.rng.random((m, n))
        normals = self.rng.standard_normal((m, n, 2)) if self._fading_on else None
        if self._use_numba:
            rsrp, rx_mw = self._channel_step_numba(pos, uniform, normals)
        else:
            p_los, base_db, dist_db = self._geometry(pos)
            moved_m = np.sqrt(((pos - self._prev_pos_m) ** 2).sum(axis=1))
            self._los.step(p_los, los_correlation(moved_m, self._los_dcorr_m)[:, None], uniform)
            if self._fading_on:
                self._fading.advance(RicianFading.to_complex(normals))
            rsrp, rx_mw = self._received(base_db, dist_db)
        self._prev_pos_m = pos.copy()  # never alias the caller's (possibly in-place updated) array
        self._rsrp_dbm, self._rx_mw = rsrp, rx_mw

        old = self.serving
        target, handover, refused = self._associate(req, rx_mw)
        self.serving = np.where(handover, target, old) if handover.any() else old
        if self.handover_interruption_s > 0:
            self._outage_left_s[handover] = self.handover_interruption_s
            lost_s = np.minimum(self._outage_left_s, self.dt_s)
            self._outage_frac = lost_s / self.dt_s  # share of this step without a link
            self._outage_left_s -= lost_s
        state = self._evaluate(rsrp, rx_mw, handover, refused)

        c = self.counters
        if self._use_numba:
            kernels.update_counters(handover, refused, self.serving, old, target, state.overload, c.uav_steps,
                                    c.uav_handovers, c.uav_refused, c.node_handovers_in, c.node_handovers_out,
                                    c.node_refused, c.node_overload_steps, c.node_overload_uav_steps)
            self.last = state
            return state
        c.uav_steps += 1
        c.uav_handovers += handover
        c.uav_refused += refused
        if handover.any():
            c.node_handovers_in += np.bincount(self.serving[handover], minlength=n)
            c.node_handovers_out += np.bincount(old[handover], minlength=n)
        if refused.any():
            c.node_refused += np.bincount(target[refused], minlength=n)
        c.node_overload_steps += state.overload > 0
        c.node_overload_uav_steps += state.overload
        self.last = state
        return state

    def reset_uavs(self, idx, pos_m) -> LinkState:
        """Respawned UAVs ``idx`` get fresh channels and attach to their best node (no
        handover counted); their per-UAV counters and outage are cleared.

        The other UAVs keep this step's channel draws and handover flags; their rates are
        recomputed for the new loads. Returns the refreshed state (fading not advanced).

        :param idx: UAV slots ``(k,)`` int
        :param pos_m: all UAV positions ``(M, 3)`` [m] (the respawned ones at their spawn)
        """
        if self.last is None:
            raise RuntimeError("ITNTN.reset_uavs() called before reset()")
        idx = np.unique(np.asarray(idx, dtype=np.int64).ravel())
        if idx.size and (idx[0] < 0 or idx[-1] >= self.num_uavs):
            raise ValueError(f"reset_uavs: idx must be in [0, {self.num_uavs}), got {idx.tolist()}")
        pos = self._checked_positions(pos_m)
        others = np.ones(self.num_uavs, dtype=bool)
        others[idx] = False
        changed_rows = None
        if self._rx_mw is not None and self._others_unmoved(pos, others):
            changed_rows = ~others
            # the others did not move: only the k respawned rows are recomputed (O(k N), not O(M N))
            p_los, base_db, dist_db = self._geometry(pos[idx])
            self._los.reset_rows(idx, p_los, self.rng)
            self._fading.reset_rows(idx, self.rng)
            rsrp, rx_mw = self._rsrp_dbm.copy(), self._rx_mw.copy()
            rsrp[idx], rx_mw[idx] = self._received(base_db, dist_db, rows=idx)
        else:
            p_los, base_db, dist_db = self._geometry(pos)
            self._los.reset_rows(idx, p_los[idx], self.rng)
            self._fading.reset_rows(idx, self.rng)
            rsrp, rx_mw = self._received(base_db, dist_db)
        load_others = np.bincount(self.serving[others], minlength=self.num_nodes)
        self.serving = self.serving.copy()
        self.serving[idx] = self._best_nodes(rx_mw[idx], load_others, rsrp[idx])
        self.counters.clear_uavs(idx)
        self._outage_left_s[idx] = 0.0
        self._outage_frac[idx] = 0.0
        self._prev_pos_m = pos.copy()
        self._rsrp_dbm, self._rx_mw = rsrp, rx_mw
        handover, refused = self.last.handover.copy(), self.last.refused.copy()
        handover[idx] = False
        refused[idx] = False
        self.last = self._evaluate(rsrp, rx_mw, handover, refused, changed_rows)
        return self.last

    def set_override(self, forced=None, forbidden=None) -> None:
        """External association control (the HAPS directives), kept until changed.

        :param forced: ``(M,)`` int, node each UAV must request (``-1`` = none); replaces
            the UAV's own request, ignores ``forbidden`` and still passes admission.
            ``None`` clears it.
        :param forbidden: ``(M, N)`` bool, nodes a UAV may not hand over into (its own
            requests for them are refused; it is not evicted from a node it is on).
            ``None`` clears it.
        """
        m, n = self.num_uavs, self.num_nodes
        if forced is not None:
            forced = np.asarray(forced)
            if forced.shape != (m,) or forced.dtype.kind not in "iu":
                raise ValueError(f"set_override: forced must be an int array of shape ({m},), got "
                                 f"{forced.dtype} {forced.shape}")
            if forced.size and (forced.min() < -1 or forced.max() >= n):
                raise ValueError(f"set_override: forced values must be in [-1, {n}), got "
                                 f"min {forced.min()}, max {forced.max()}")
            forced = forced.astype(np.int64) if (forced >= 0).any() else None
        if forbidden is not None:
            forbidden = np.asarray(forbidden)
            if forbidden.shape != (m, n) or forbidden.dtype != bool:
                raise ValueError(f"set_override: forbidden must be a bool array of shape ({m}, {n}), got "
                                 f"{forbidden.dtype} {forbidden.shape}")
            forbidden = forbidden.copy() if forbidden.any() else None
        self.forced, self.forbidden = forced, forbidden

    # ------------------------------------------------------------------ internals
    def _check_positions(self, pos_m) -> np.ndarray:
        pos = np.asarray(pos_m, dtype=float)
        if pos.shape != (self.num_uavs, 3):
            raise ValueError(f"pos_m must have shape ({self.num_uavs}, 3), got {pos.shape}")
        lo, hi = pos.min(axis=0), pos.max(axis=0)  # NaN propagates into lo / hi
        size = self.airspace_size_m
        if (lo >= 0.0).all() and (hi <= size).all():
            return pos
        finite = np.isfinite(pos).all(axis=1)
        if not finite.all():
            m = int(np.flatnonzero(~finite)[0])
            raise ValueError(f"pos_m[{m}] = {pos[m].tolist()} is not finite (UAV {m}); positions must be "
                             "finite numbers in metres")
        if self._clip_positions:
            return np.clip(pos, 0.0, size)
        below, above = pos < 0.0, pos > size
        m = int(np.flatnonzero((below | above).any(axis=1))[0])
        k = int(np.flatnonzero(below[m] | above[m])[0])
        axis = "xyz"[k]
        bound = f"{axis} = {pos[m, k]} < 0.0" if below[m, k] else \
            f"{axis} = {pos[m, k]} > {size[k]} (scenario.airspace_size_m[{k}])"
        raise ValueError(f"pos_m[{m}] = {pos[m].tolist()} is outside the airspace "
                         f"[0, {size[0]}] x [0, {size[1]}] x [0, {size[2]}] m (UAV {m}): {bound}")

    def _checked_positions(self, pos_m) -> np.ndarray:
        """``_check_positions`` with the compiled test first (same errors)."""
        pos = np.asarray(pos_m, dtype=float)
        if (self._use_numba and pos.shape == (self.num_uavs, 3)
                and kernels.first_invalid_position(pos, self.airspace_size_m) < 0):
            return pos
        return self._check_positions(pos)

    def _others_unmoved(self, pos: np.ndarray, others: np.ndarray) -> bool:
        """The UAVs ``others (M,) bool`` are where the last radio evaluation had them."""
        prev = self._prev_pos_m
        if self._use_numba and pos.flags.c_contiguous and prev.flags.c_contiguous:
            return bool(kernels.rows_equal_except(pos, prev, ~others))
        return bool(np.array_equal(pos[others], prev[others]))

    def _fast_checks(self, pos_m, requested):
        """Compiled fast path of ``_check_positions`` + ``_check_requests`` (same errors)."""
        pos = np.asarray(pos_m, dtype=float)
        req = np.asarray(requested)
        if pos.shape != (self.num_uavs, 3) or req.shape != (self.num_uavs,) or req.dtype.kind not in "iu":
            return self._check_positions(pos), self._check_requests(req)
        if kernels.first_invalid_position(pos, self.airspace_size_m) >= 0:
            pos = self._check_positions(pos)  # raises with the message, or clips
        if kernels.first_invalid_request(req, self.num_nodes) >= 0:
            self._check_requests(req)  # raises
        return pos, req

    def _check_requests(self, requested) -> np.ndarray:
        req = np.asarray(requested)
        if req.shape != (self.num_uavs,) or req.dtype.kind not in "iu":
            raise ValueError(f"requested must be an int array of shape ({self.num_uavs},), got "
                             f"{req.dtype} {req.shape}")
        lo, hi = req.min(), req.max()
        if lo < -1 or hi >= self.num_nodes:
            m = int(np.flatnonzero((req < -1) | (req >= self.num_nodes))[0])
            raise ValueError(f"requested[{m}] = {req[m]} is not a node (UAV {m}); allowed: -1 (stay) "
                             f"or 0 … {self.num_nodes - 1}")
        return req

    def _geometry(self, pos: np.ndarray):
        """LoS probability, distance-free link budget and distance term, each ``(M, N)``.

        :return: ``p_los``; ``base_db`` = P_c + G - FSPL(1 m) [dB]; ``dist_db`` =
            10 log10(d / 1 m), d >= 1 m [dB per unit exponent]
        """
        npos = self.node_pos_m
        dx = pos[:, 0:1] - npos[:, 0]
        dy = pos[:, 1:2] - npos[:, 1]
        dz = npos[:, 2] - pos[:, 2:3]  # > 0: node above the UAV
        rh2 = dx * dx + dy * dy
        dist_db = 5.0 * np.log10(np.maximum(rh2 + dz * dz, REFERENCE_DISTANCE_M ** 2))
        angle_deg = np.degrees(np.arctan2(dz, np.sqrt(rh2)))  # UAV's depression seen from the node
        if self._los_model == "always_los":
            p_los = np.ones_like(angle_deg)
        else:
            a, b = self._los_a, self._los_b
            p_los = 1.0 / (1.0 + a * np.exp(-b * (np.abs(angle_deg) - a)))
        gain = tbs_vertical_gain_dbi(angle_deg, *self._tbs_pattern)
        gain[:, self.haps_index] = self._haps_gain_dbi
        return p_los, gain + self._tx_minus_ref_db, dist_db

    def _channel_step_numba(self, pos: np.ndarray, uniform: np.ndarray, normals: np.ndarray | None):
        """The compiled equivalent of ``_geometry`` + LoS step + fading step + ``_received``."""
        m, n = uniform.shape
        rsrp, rx_mw = np.empty((m, n)), np.empty((m, n))
        f = self._fading
        kernels.channel_step(
            pos, self._prev_pos_m, self.node_pos_m, self.haps_index, self._tx_minus_ref_db,
            self._tbs_pattern_arr, self._haps_gain_dbi, self._los_model == "always_los", self._los_a,
            self._los_b, self._los_dcorr_m, self._eta_los, self._eta_nlos, self._los.los, uniform,
            self._fading_on, f.scatter, normals if normals is not None else self._no_normals,
            f.rho, f.innovation, f.los_amplitude, f.los_scatter, rsrp, rx_mw)
        return rsrp, rx_mw

    def _received(self, base_db: np.ndarray, dist_db: np.ndarray, rows: np.ndarray | None = None):
        """Large-scale received power [dBm] (current LoS states) and faded power [mW], ``(M, N)``
        (``(k, N)`` for the UAVs ``rows``, whose geometry ``base_db`` / ``dist_db`` holds)."""
        los = self._los.los if rows is None else self._los.los[rows]
        rsrp = base_db - np.where(los, self._eta_los, self._eta_nlos) * dist_db
        rx_mw = np.exp(rsrp * _DB_TO_NEPER)
        if self._fading_on:
            rx_mw *= self._fading.power(los, rows)
        return rsrp, rx_mw

    def _sinr(self, rx_mw: np.ndarray, load: np.ndarray | None) -> np.ndarray:
        """Eq. (1) for every pair: ``P_c G / (N_0 B_c + sum_{c' in tier, active} P_c' G')``.

        ``load=None`` treats every node as transmitting (initial association).
        """
        w = self._interferers
        if load is not None and self._interference_from == "loaded":
            w = w * (load > 0)[:, None]
        return rx_mw / (self._noise_mw + rx_mw @ w)

    def _associate(self, req: np.ndarray, rx_mw: np.ndarray):
        """Requests -> (target, handover, refused), all ``(M,)``; C3 holds by construction."""
        serving = self.serving
        forced = self.forced
        if self._use_numba:
            m = self.num_uavs
            target, move, refused = np.empty(m, np.int64), np.empty(m, bool), np.empty(m, bool)
            kernels.associate(req, serving, self._arange if forced is None else forced, forced is not None,
                              self._no_forbidden if self.forbidden is None else self.forbidden,
                              self.forbidden is not None, target, move, refused)
        else:
            target = np.where(req < 0, serving, req)
            if forced is not None:
                target = np.where(forced >= 0, forced, target)
            move = target != serving
            refused = np.zeros_like(move)
            if self.forbidden is not None:
                blocked = move & self.forbidden[self._arange, target]
                if forced is not None:
                    blocked &= forced < 0
                refused |= blocked
                move &= ~blocked
        if self._hard_admission and move.any():
            free = np.maximum(self.quota - np.bincount(serving, minlength=self.num_nodes), 0)
            admitted = self._admit(move, target, rx_mw[self._arange, target], free)
            refused |= move & ~admitted
            move = admitted
        return target, move, refused

    @staticmethod
    def _admit(candidate: np.ndarray, target: np.ndarray, priority: np.ndarray, free: np.ndarray) -> np.ndarray:
        """Admit at most ``free[c]`` candidates into each node c, strongest ``priority`` first.

        Slots freed by UAVs leaving a node in the same step open only at the next step
        (conservative: no swap deadlock resolution). Ties break by lower UAV index.
        """
        cand = np.flatnonzero(candidate)
        t = target[cand]
        order = np.lexsort((cand, -priority[cand], t))
        t_sorted = t[order]
        rank = np.arange(cand.size) - np.searchsorted(t_sorted, t_sorted, side="left")
        admitted = np.zeros_like(candidate)
        admitted[cand[order[rank < free[t_sorted]]]] = True
        return admitted

    def _best_nodes(self, rx_mw: np.ndarray, load: np.ndarray, rsrp_db: np.ndarray | None = None) -> np.ndarray:
        """Initial association of ``k`` UAVs (rows of ``rx_mw``) given the other UAVs' ``load``.

        ``radio.initial_attach=rsrp_with_room`` (default, cell selection): in rounds over each
        UAV's RSRP preference list (N rounds, vectorized over UAVs), the strongest first, a UAV
        attaches to the best node that still has room (``Q_c - load`` > 0); UAVs left over when
        every node is full take their best-RSRP node. ``best_sinr``: the best SINR as in
        eq. (1) (``radio.interference_from``), within the free quotas only under hard admission.
        """
        if self._attach_rsrp and rsrp_db is not None:
            score = np.asarray(rsrp_db, dtype=np.float64)
            within_quota = True
        else:
            score = self._sinr(rx_mw, load)  # 'all': every node transmits; 'loaded': only nodes with users
            within_quota = self._hard_admission
        best = np.argmax(score, axis=1)
        if not within_quota:
            return best
        k = score.shape[0]
        pref = np.argsort(-score, axis=1, kind="stable")
        free = np.maximum(self.quota - load, 0)
        if self._use_numba:
            chosen = np.empty(k, dtype=np.int64)
            kernels.attach_with_room(pref, np.ascontiguousarray(score), free.astype(np.int64), chosen)
            return np.where(chosen < 0, best, chosen)
        chosen = np.full(k, -1, dtype=np.int64)
        rows = np.arange(k)
        for r in range(self.num_nodes):  # rounds over preference rank, not over UAVs
            open_ = chosen < 0
            if not open_.any():
                break
            target = pref[:, r]
            ok = self._admit(open_, target, score[rows, target], free)
            chosen[ok] = target[ok]
            free = free - np.bincount(target[ok], minlength=self.num_nodes)
        return np.where(chosen < 0, best, chosen)

    def _evaluate(self, rsrp: np.ndarray, rx_mw: np.ndarray, handover: np.ndarray,
                  refused: np.ndarray, changed_rows: np.ndarray | None = None) -> LinkState:
        """SINR, rates (eq. 2) with sharing, outage and HAPS cap, WR (eq. 3), loads.

        ``changed_rows (M,) bool``: the only rows whose received powers changed since the last
        evaluation (compiled path): the others keep their SINRs if the same nodes transmit;
        every rate is recomputed. None: every row is recomputed."""
        serving, n = self.serving, self.num_nodes
        load = np.bincount(serving, minlength=n)
        if self._use_numba:
            m = self.num_uavs
            rate, wr = np.empty(m), np.empty(m)
            loaded_only = self._interference_from == "loaded"
            prev = self._se_cache
            if (changed_rows is not None and prev is not None
                    and (not loaded_only or np.array_equal(load > 0, prev[2]))):
                recompute, sinr_db, se = changed_rows, prev[0].copy(), prev[1].copy()  # same transmitters
            else:
                recompute, sinr_db, se = self._all_rows, np.empty((m, n)), np.empty(m)
            demand, backhaul, total = kernels.sinr_rates(
                rx_mw, self._noise_mw, self._interferers, load, loaded_only, serving,
                self.bandwidth_hz, self._equal_share, self._outage_frac, self.haps_index,
                self.haps_capacity_bps, self.handover_penalty_mbps, handover, recompute, sinr_db, se, rate, wr)
            self._se_cache = (sinr_db, se, load > 0)
            return LinkState(
                serving=serving.copy(), handover=handover, refused=refused, sinr_db=sinr_db, rsrp_dbm=rsrp,
                rate_bps=rate, wr_mbps=wr, load=load, overload=np.maximum(load - self.quota, 0),
                haps_backhaul_bps=backhaul, haps_demand_bps=demand, throughput_bps=total)
        sinr = self._sinr(rx_mw, load)
        rate = self.bandwidth_hz[serving] * np.log2(1.0 + sinr[self._arange, serving])
        if self._equal_share:
            rate /= load[serving]
        if self.handover_interruption_s > 0:
            rate *= 1.0 - self._outage_frac
        on_haps = serving == self.haps_index
        demand = float(rate @ on_haps)  # sum of HAPS users' rates
        backhaul = demand
        if demand > self.haps_capacity_bps:
            rate = np.where(on_haps, rate * (self.haps_capacity_bps / demand), rate)
            backhaul = self.haps_capacity_bps
        wr = rate * 1e-6 - self.handover_penalty_mbps * handover
        return LinkState(
            serving=serving.copy(), handover=handover, refused=refused,
            sinr_db=10.0 * np.log10(sinr), rsrp_dbm=rsrp, rate_bps=rate, wr_mbps=wr,
            load=load, overload=np.maximum(load - self.quota, 0),
            haps_backhaul_bps=backhaul, haps_demand_bps=demand, throughput_bps=float(rate.sum()),
        )
