"""Compiled (numba) forms of the per-tick array work of the edge agents, same numbers as
the numpy reference functions they mirror (tests compare them). At M = 30 a tick is ~20
small numpy calls per function, each costing microseconds right after an env step (cold
caches); one compiled call replaces them. ``None`` without numba (numpy path used)."""

from __future__ import annotations

import numpy as np

try:
    from numba import njit
except ImportError:  # pragma: no cover
    njit = None


def _semantic_codes(nb_id, nb_dist, nb_ok, wr, target_dist, p, ids, dist, zone, link, target):  # pragma: no cover
    """Nearest neighbour and L(o) codes of every UAV (mirrors ``semantics.discretize``).

    ``nb_id, nb_dist, nb_ok (M,)``: nearest neighbour of the env's sensing (index, [m], in
    range); p = [sensing_range_m, d_safe_m, warning_factor * d_safe_m, wr_stable_mbps,
    target_near_m, target_far_m]. Writes ``ids`` (-1: none), ``dist`` [m] (inf: none) and
    the int8 codes ``zone``, ``link``, ``target``."""
    for i in range(nb_id.shape[0]):
        d = nb_dist[i]
        if nb_ok[i] and d <= p[0]:
            ids[i], dist[i] = nb_id[i], d
        else:
            ids[i], dist[i] = -1, np.inf
            d = np.inf
        zone[i] = 2 if d < p[1] else (1 if d <= p[2] else 0)  # Critical / Warning / Safe
        w = wr[i]
        link[i] = 2 if w < 0.0 else (0 if w >= p[3] else 1)  # Hand-over / Stable / Degraded
        t = target_dist[i]
        target[i] = 2 if t <= p[4] else (1 if t <= p[5] else 0)  # Near / Approaching / Far


semantic_codes_kernel = njit(cache=True)(_semantic_codes) if njit is not None else None


def _memory_open(idx, kin, kin_sq, nz, ls, ts, count, open_slot,
                 b_kin, b_kin_sq, b_nz, b_ls, b_ts, b_outcome, b_success, b_valid, b_usable):  # pragma: no cover
    """``FewShotMemory.open`` for UAVs ``idx`` (unique): row r goes to slot
    ``count[idx[r]] % capacity`` of UAV idx[r]; buffers ``b_* (M, C, ...)``."""
    cap = b_kin.shape[1]
    for r in range(idx.shape[0]):
        u = idx[r]
        s = count[u] % cap
        for d in range(b_kin.shape[2]):
            b_kin[u, s, d] = kin[r, d]
        b_kin_sq[u, s] = kin_sq[r]
        b_nz[u, s], b_ls[u, s], b_ts[u, s] = nz[r], ls[r], ts[r]
        b_outcome[u, s] = np.nan
        b_success[u, s] = b_valid[u, s] = b_usable[u, s] = False
        open_slot[u] = s
        count[u] += 1


def _memory_close(idx, outcome, crashed, weights, rho_thresh, open_slot,
                  b_weights, b_outcome, b_success, b_valid, b_usable):  # pragma: no cover
    """``FewShotMemory.close`` for UAVs ``idx`` (unique); UAVs without an open slot skipped."""
    for r in range(idx.shape[0]):
        u = idx[r]
        s = open_slot[u]
        if s < 0:
            continue
        out = outcome[r]
        b_outcome[u, s] = out
        for d in range(3):
            b_weights[u, s, d] = weights[r, d]
        ok = (not crashed[r]) and out >= rho_thresh
        b_success[u, s] = b_usable[u, s] = ok
        b_valid[u, s] = True
        open_slot[u] = -1


def _memory_close_flights(idx, reward_sum, alpha_sum, start, step, alpha_now, crashed, rho_thresh, open_slot,
                          b_weights, b_outcome, b_success, b_valid, b_usable):  # pragma: no cover
    """``FewShotMemory.close_flights``: :func:`_memory_close` of UAVs ``idx`` (unique) with the
    weights ``alpha_sum[u] / (step - start[u])``, ``alpha_now[u]`` for an interval of no step
    (per-UAV inputs (M, ...), read at ``idx``)."""
    for r in range(idx.shape[0]):
        u = idx[r]
        s = open_slot[u]
        if s < 0:
            continue
        n = step - start[u]
        out = reward_sum[u]
        b_outcome[u, s] = out
        for d in range(3):
            b_weights[u, s, d] = alpha_sum[u, d] / n if n > 0 else alpha_now[u, d]
        ok = (not crashed[r]) and out >= rho_thresh
        b_success[u, s] = b_usable[u, s] = ok
        b_valid[u, s] = True
        open_slot[u] = -1


memory_open_kernel = njit(cache=True)(_memory_open) if njit is not None else None
memory_close_kernel = njit(cache=True)(_memory_close) if njit is not None else None
memory_close_flights_kernel = njit(cache=True)(_memory_close_flights) if njit is not None else None


def _memory_knn(idx, q, kin, kin_sq, usable, slots, found):  # pragma: no cover
    """``FewShotMemory.retrieve``: for row r (UAV ``idx[r]``, query ``q[r]`` (D,)) the k =
    ``slots.shape[1]`` usable slots nearest to q, nearest first (ties: lower slot first), by
    the same formula ``|a|^2 - 2 a.q + |q|^2``. Unfilled places: slot 0, found False."""
    k = slots.shape[1]
    best = np.empty(k)
    for r in range(idx.shape[0]):
        u = idx[r]
        qq = 0.0
        for d in range(q.shape[1]):
            qq += q[r, d] * q[r, d]
        n = 0
        for s in range(kin.shape[1]):
            if not usable[u, s]:
                continue
            dot = 0.0
            for d in range(q.shape[1]):
                dot += kin[u, s, d] * q[r, d]
            dist = kin_sq[u, s] - 2.0 * dot + qq
            if n == k and not dist < best[k - 1]:
                continue
            j = n if n < k else k - 1  # insertion: shift the larger ones right
            while j > 0 and dist < best[j - 1]:
                best[j] = best[j - 1]
                slots[r, j] = slots[r, j - 1]
                j -= 1
            best[j] = dist
            slots[r, j] = s
            if n < k:
                n += 1
        for j in range(k):
            found[r, j] = j < n
            if j >= n:
                slots[r, j] = 0


memory_knn_kernel = njit(cache=True)(_memory_knn) if njit is not None else None


def _example_codes(idx, slots, found, weights, neighbour_zone, link_state, codes):  # pragma: no cover
    """``EdgeAgents._example_codes`` in one pass: ``codes[r, j]`` of the example in slot
    ``slots[r, j]`` of UAV ``idx[r]`` (-1 where none was found), from its neighbour and link
    codes and its weights in hundredths (``rint(w * 100)``). Returns False (codes unusable)
    when a found example's weight is outside [0, 1] or not a number."""
    for r in range(idx.shape[0]):
        u = idx[r]
        for j in range(slots.shape[1]):
            if not found[r, j]:
                codes[r, j] = -1
                continue
            s = slots[r, j]
            c = (np.int64(neighbour_zone[u, s]) * 3 + np.int64(link_state[u, s])) * 101
            for d in range(3):
                w = np.rint(weights[u, s, d] * 100.0)
                if not (w >= 0.0 and w <= 100.0):
                    return False
                c = (c + np.int64(w)) * 101 if d < 2 else c + np.int64(w)
            codes[r, j] = c
    return True


example_codes_kernel = njit(cache=True)(_example_codes) if njit is not None else None


def _stale_hits(callers, open_, stale, ids, out):  # pragma: no cover
    """``CallScheduler.discard`` for one batch whose ``callers`` ascend strictly: each of ``ids``
    (ascending) found open and not yet stale is marked stale and its position written to
    ``out``; returns how many (``out[:n]`` ascends)."""
    n, lo, m = 0, 0, callers.shape[0]
    for c in ids:
        hi = m
        while lo < hi:  # the first position with callers >= c (ids ascend: search from the last)
            mid = (lo + hi) // 2
            if callers[mid] < c:
                lo = mid + 1
            else:
                hi = mid
        if lo < m and callers[lo] == c and open_[lo] and not stale[lo]:
            stale[lo] = True
            out[n] = lo
            n += 1
    return n


stale_hits_kernel = njit(cache=True)(_stale_hits) if njit is not None else None
