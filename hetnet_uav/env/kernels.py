"""Compiled (numba) observation builder and brute-force K-nearest kernel, same numbers as the numpy path.

``build_obs_kernel`` fills the ``(M, obs_dim)`` float32 observation (or the rows asked for) from the K
nearest neighbours that :func:`hetnet_uav.env.neighbours.nearest_neighbours_compiled` finds.
``k_nearest_kernel`` is that search's brute-force path for small swarms (insertion into a K-long
sorted list per UAV, ties to the lower index, like the stable argsort of the numpy reference
:func:`hetnet_uav.env.neighbours.nearest_neighbours`). The kernels live in this file because
numba keeps its disk cache per source file; the search itself (reference, dispatch, cache) is in
:mod:`hetnet_uav.env.neighbours`, which imports them: this module imports nothing of the env.
"""

from __future__ import annotations

import math

import numpy as np

try:
    from numba import njit
except ImportError:  # pragma: no cover
    njit = None

# index of each group's start column in the ``starts`` vector (-1 = group off)
OWN, ATT, TGT, NB, LINK, MEAS, LOADS, WEIGHTS, DIRECTIVE = range(9)


def _build_obs(pos, vel, target, quat, rates, serving, wr, sinr, rsrp, load_frac, alpha, directive,
               starts, k, p, out, nb_idx, nb_dist, rows):  # pragma: no cover - compiled
    """p = [size_x, size_y, size_z, diag, v_scale, rates_scale, range, rate_scale, sinr_scale,
    rsrp_offset, rsrp_scale, clip]. Reads the K nearest neighbours ``nb_idx (M, K)`` (-1: none),
    ``nb_dist (M, K)`` [m]; writes row ``o`` of ``out (R, D)`` (zeroed here) for UAV ``rows[o]``
    (the inputs stay whole: a neighbour may be any UAV)."""
    n = sinr.shape[1]
    clip = p[11]
    for o in range(rows.shape[0]):
        i = rows[o]
        for c in range(out.shape[1]):
            out[o, c] = 0.0
        a = starts[OWN]
        if a >= 0:
            for d in range(3):
                out[o, a + d] = pos[i, d] * (2.0 / p[d]) - 1.0
                out[o, a + 3 + d] = vel[i, d] * (1.0 / p[4])
        a = starts[ATT]
        if a >= 0:
            for d in range(4):
                out[o, a + d] = quat[i, d]
            for d in range(3):
                out[o, a + 4 + d] = rates[i, d] * (1.0 / p[5])
        a = starts[TGT]
        if a >= 0:
            s2 = 0.0
            for d in range(3):
                r = target[i, d] - pos[i, d]
                s2 += r * r
                out[o, a + d] = r / p[d]
            out[o, a + 3] = math.sqrt(s2) * (1.0 / p[3])
        # the K nearest (nearest first, from nearest_neighbours_compiled), masked by the sensing range
        a = starts[NB]
        if a >= 0:
            for q in range(k):
                j = nb_idx[i, q]
                if j < 0 or nb_dist[i, q] > p[6]:
                    continue
                b = a + 7 * q
                for d in range(3):
                    out[o, b + d] = (pos[j, d] - pos[i, d]) * (1.0 / p[6])
                    out[o, b + 3 + d] = (vel[j, d] - vel[i, d]) * (1.0 / p[4])
                out[o, b + 6] = 1.0
        a = starts[LINK]
        if a >= 0:
            out[o, a + serving[i]] = 1.0
            out[o, a + n] = wr[i] * (1.0 / p[7])
        a = starts[MEAS]
        if a >= 0:
            for c in range(n):
                out[o, a + c] = sinr[i, c] * (1.0 / p[8])
                out[o, a + n + c] = (rsrp[i, c] - p[9]) * (1.0 / p[10])
        a = starts[LOADS]
        if a >= 0:
            for c in range(n):
                out[o, a + c] = load_frac[c]
        a = starts[WEIGHTS]
        if a >= 0:
            for d in range(3):
                out[o, a + d] = alpha[i, d]
        a = starts[DIRECTIVE]
        if a >= 0:
            out[o, a + directive[i]] = 1.0
        for c in range(out.shape[1]):
            v = out[o, c]
            if v != v:  # NaN
                out[o, c] = 0.0
            elif v > clip:
                out[o, c] = clip
            elif v < -clip:
                out[o, c] = -clip


build_obs_kernel = njit(cache=True)(_build_obs) if njit is not None else None


def _k_nearest(pos, k, nb_idx, nb_dist):  # pragma: no cover - compiled
    """K nearest other UAVs of every UAV (all distances, nearest first, ties to the lower
    index): the same insertion search as in ``_build_obs``. Writes ``nb_idx (M, K)`` (-1:
    none) and ``nb_dist (M, K)`` [m] (inf: none)."""
    m = pos.shape[0]
    for i in range(m):
        for q in range(k):
            nb_idx[i, q] = -1
            nb_dist[i, q] = np.inf
        for j in range(m):
            if j == i:
                continue
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            dz = pos[j, 2] - pos[i, 2]
            # summation order of numpy's einsum over 3 components, so the distances equal
            # the numpy path's to the last bit
            dd = math.sqrt((dx * dx + dz * dz) + dy * dy)
            if k > 0 and dd < nb_dist[i, k - 1]:
                q = k - 1
                while q > 0 and dd < nb_dist[i, q - 1]:
                    nb_dist[i, q] = nb_dist[i, q - 1]
                    nb_idx[i, q] = nb_idx[i, q - 1]
                    q -= 1
                nb_dist[i, q] = dd
                nb_idx[i, q] = j


k_nearest_kernel = njit(cache=True)(_k_nearest) if njit is not None else None
