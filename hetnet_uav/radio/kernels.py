"""Numba kernels for the ITNTN step path (same arithmetic as the numpy reference path).

Random draws stay with the caller's numpy Generator and are passed in, so the numba and
numpy backends consume the same stream and give the same results (up to float rounding).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_DB_TO_NEPER = math.log(10.0) / 10.0
_RAD_TO_DEG = 180.0 / math.pi
_SQRT_HALF = math.sqrt(0.5)


@njit(cache=True)
def channel_step(pos, prev_pos, node_pos, haps_index, tx_minus_ref_db, tbs_pattern, haps_gain_dbi,
                 always_los, los_a, los_b, los_dcorr_m, eta_los, eta_nlos, los, uniform,
                 fading_on, scatter, normals, fading_rho, fading_innovation, los_amplitude, los_scatter,
                 rsrp_out, rx_out):  # pragma: no cover - compiled
    """Geometry, LoS chain, AR(1) fading and received power for every (UAV, node) pair.

    Updates ``los`` (M, N) bool and ``scatter`` (M, N) complex in place; writes the
    large-scale received power [dBm] to ``rsrp_out`` and the faded power [mW] to ``rx_out``.
    """
    m_count, n_count = rx_out.shape
    peak, tilt, beamwidth, sla = tbs_pattern[0], tbs_pattern[1], tbs_pattern[2], tbs_pattern[3]
    for m in range(m_count):
        ddx = pos[m, 0] - prev_pos[m, 0]
        ddy = pos[m, 1] - prev_pos[m, 1]
        ddz = pos[m, 2] - prev_pos[m, 2]
        keep = 1.0 - math.exp(-math.sqrt(ddx * ddx + ddy * ddy + ddz * ddz) / los_dcorr_m)
        for c in range(n_count):
            dx = pos[m, 0] - node_pos[c, 0]
            dy = pos[m, 1] - node_pos[c, 1]
            dz = node_pos[c, 2] - pos[m, 2]
            rh2 = dx * dx + dy * dy
            dist_db = 5.0 * math.log10(max(rh2 + dz * dz, 1.0))
            angle = math.atan2(dz, math.sqrt(rh2)) * _RAD_TO_DEG
            if always_los:
                p = 1.0
            else:
                p = 1.0 / (1.0 + los_a * math.exp(-los_b * (abs(angle) - los_a)))
            if c == haps_index:
                gain = haps_gain_dbi
            else:
                x = (angle - tilt) / beamwidth
                gain = peak - min(12.0 * x * x, sla)
            state = los[m, c]
            flip = ((1.0 - p) if state else p) * keep
            if uniform[m, c] < flip:
                state = not state
            los[m, c] = state
            rsrp = gain + tx_minus_ref_db[c] - (eta_los if state else eta_nlos) * dist_db
            rsrp_out[m, c] = rsrp
            mw = math.exp(rsrp * _DB_TO_NEPER)
            if fading_on:
                s = fading_rho * scatter[m, c] + fading_innovation * _SQRT_HALF * complex(normals[m, c, 0],
                                                                                          normals[m, c, 1])
                scatter[m, c] = s
                if state:
                    re = los_amplitude + los_scatter * s.real
                    im = los_scatter * s.imag
                else:
                    re = s.real
                    im = s.imag
                mw *= re * re + im * im
            rx_out[m, c] = mw


@njit(cache=True)
def sinr_rates(rx_mw, noise_mw, interferers, load, loaded_only, serving, bandwidth_hz, equal_share,
               outage_frac, haps_index, haps_capacity_bps, penalty_mbps, handover, recompute,
               sinr_db_out, se_out, rate_out, wr_out):  # pragma: no cover - compiled
    """Eq. (1) for every pair, eq. (2) with sharing/outage/HAPS cap, eq. (3).

    Rows with ``recompute[m]`` False keep the ``sinr_db_out`` row and the spectral efficiency
    ``se_out[m]`` = log2(1 + SINR) [bit/s/Hz] of the serving node they hold (the caller's, from
    an evaluation with the same received powers and transmitting nodes): only their rates are
    recomputed, for the new loads and the HAPS cap.

    :return: (HAPS demand before the cap, HAPS backhaul after it, total throughput) [bit/s]
    """
    m_count, n_count = rx_mw.shape
    demand = 0.0
    for m in range(m_count):
        if recompute[m]:
            for c in range(n_count):
                interference = 0.0
                for k in range(n_count):
                    w = interferers[k, c]
                    if w != 0.0 and (not loaded_only or load[k] > 0):
                        interference += rx_mw[m, k] * w
                sinr = rx_mw[m, c] / (noise_mw[c] + interference)
                sinr_db_out[m, c] = 10.0 * math.log10(sinr)
                if c == serving[m]:
                    se_out[m] = math.log2(1.0 + sinr)
        c = serving[m]
        rate = bandwidth_hz[c] * se_out[m]
        if equal_share:
            rate /= load[c]
        rate *= 1.0 - outage_frac[m]
        rate_out[m] = rate
        if c == haps_index:
            demand += rate
    scale = 1.0
    backhaul = demand
    if demand > haps_capacity_bps:
        scale = haps_capacity_bps / demand
        backhaul = haps_capacity_bps
    total = 0.0
    for m in range(m_count):
        if serving[m] == haps_index:
            rate_out[m] *= scale
        total += rate_out[m]
        wr_out[m] = rate_out[m] * 1e-6 - (penalty_mbps if handover[m] else 0.0)
    return demand, backhaul, total


@njit(cache=True)
def first_invalid_position(pos, size_m):  # pragma: no cover - compiled
    """Index of the first UAV with a NaN/inf coordinate or one outside ``[0, size]``, else -1."""
    for m in range(pos.shape[0]):
        for k in range(3):
            v = pos[m, k]
            if not (v >= 0.0 and v <= size_m[k]):  # False for NaN too
                return m
    return -1


@njit(cache=True)
def first_invalid_request(req, num_nodes):  # pragma: no cover - compiled
    """Index of the first request outside ``[-1, num_nodes)``, else -1."""
    for m in range(req.shape[0]):
        if req[m] < -1 or req[m] >= num_nodes:
            return m
    return -1


@njit(cache=True)
def associate(req, serving, forced, use_forced, forbidden, use_forbidden, target, move, refused):  # pragma: no cover
    """Requests -> target node, granted move, refused (before hard admission), per UAV."""
    for m in range(req.shape[0]):
        t = serving[m] if req[m] < 0 else req[m]
        is_forced = use_forced and forced[m] >= 0
        if is_forced:
            t = forced[m]
        target[m] = t
        want = t != serving[m]
        blocked = want and use_forbidden and (not is_forced) and forbidden[m, t]
        move[m] = want and not blocked
        refused[m] = blocked


@njit(cache=True)
def update_counters(handover, refused, serving, old, target, overload, uav_steps, uav_handovers, uav_refused,
                    node_in, node_out, node_refused, node_overload_steps, node_overload_uav_steps):  # pragma: no cover
    """Add one step to the per-UAV and per-node counters (see ``RadioCounters``)."""
    for m in range(handover.shape[0]):
        uav_steps[m] += 1
        if handover[m]:
            uav_handovers[m] += 1
            node_in[serving[m]] += 1
            node_out[old[m]] += 1
        if refused[m]:
            uav_refused[m] += 1
            node_refused[target[m]] += 1
    for c in range(overload.shape[0]):
        if overload[c] > 0:
            node_overload_steps[c] += 1
            node_overload_uav_steps[c] += overload[c]


@njit(cache=True)
def rows_equal_except(a, b, skip):  # pragma: no cover - compiled
    """True if every row of ``a`` and ``b (M, D)`` outside the mask ``skip (M,)`` is equal
    (``np.array_equal(a[~skip], b[~skip])``; NaN is unequal), without the copies."""
    for m in range(a.shape[0]):
        if skip[m]:
            continue
        for d in range(a.shape[1]):
            if not (a[m, d] == b[m, d]):
                return False
    return True


@njit(cache=True)
def attach_with_room(pref, score, free, chosen):  # pragma: no cover - compiled
    """Cell selection in rounds over preference rank (``ITNTN._best_nodes``): in round r every
    UAV still open asks for its r-th node ``pref[:, r]``; node c admits ``free[c]`` of them,
    highest ``score`` first (ties: lower row). ``chosen (k,)`` gets the node, or -1 if no node
    had room; ``free`` is used up in place."""
    k, n = pref.shape
    for q in range(k):
        chosen[q] = -1
    for r in range(n):
        for c in range(n):
            while free[c] > 0:  # admit the best open candidate of node c, one at a time
                best = -1
                for q in range(k):
                    if chosen[q] == -1 and pref[q, r] == c:
                        if best < 0 or score[q, c] > score[best, c]:
                            best = q
                if best < 0:
                    break
                chosen[best] = -2 - c  # taken this round; written below (not open, not yet final)
                free[c] -= 1
        for q in range(k):
            if chosen[q] <= -2:
                chosen[q] = -2 - chosen[q]
