"""Closest approach of every UAV to its observed neighbours under constant velocities.

The Warning zone (d_safe <= d <= 3 d_safe, Sec. IV-D) reacts to the distance of now: at a
24 m/s closing speed it is crossed in ~0.4 s, too late for a dodge to start. The closest
approach over a horizon T_h says ~T_h earlier that two UAVs are on a collision course, and
how a velocity change moves the miss distance (the safety objective's earlier danger signal
and the ``neighbour_approach`` observation group; docs/modeling/env.md).

For neighbour j of UAV m: r = x_j - x_m [m], v = v_j - v_m [m/s],
t* = clip(-r.v / |v|^2, 0, T_h) [s], d* = |r + v t*| [m] (exact for straight lines).
"""

from __future__ import annotations

import numpy as np


def _listed_pairs(pos_m, vel_mps, idx, present, rows):
    """Positions, velocities, the rows ``own (R,)``, ``present (R, K)`` and the neighbour index
    ``j (R, K)`` with absent neighbours pointing at the UAV itself (r = v = 0 there)."""
    pos = np.asarray(pos_m, dtype=np.float64)
    vel = np.asarray(vel_mps, dtype=np.float64)
    idx = np.asarray(idx)
    present = np.asarray(present, dtype=bool) & (idx >= 0)
    own = np.arange(pos.shape[0]) if rows is None else np.asarray(rows, dtype=np.int64)
    idx, present = idx[own], present[own]
    return pos, vel, own, present, np.where(present, idx, own[:, None])


def _closest(r: np.ndarray, v: np.ndarray, horizon_s: float) -> tuple[np.ndarray, np.ndarray]:
    """``(…, 3), (…, 3) -> t* (…), d* (…)``: t* = clip(-r.v / |v|^2, 0, T_h), d* = |r + v t*|."""
    vv = np.einsum("...k,...k->...", v, v)
    rv = np.einsum("...k,...k->...", r, v)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(vv > 1e-12, -rv / vv, 0.0)
    t = np.clip(t, 0.0, float(horizon_s))
    gap = r + v * t[..., None]
    return t, np.sqrt(np.einsum("...k,...k->...", gap, gap))


def _pair_closest(rx, ry, rz, vx, vy, vz, horizon_s):  # pragma: no cover - compiled
    """Closest approach of one pair under constant velocities (relative position r [m], velocity v
    [m/s]): ``(t*, d*)``, t* = clip(-r.v / |v|^2, 0, T_h) [s] (0 when |v| ~ 0), d* = |r + v t*| [m]."""
    vv = vx * vx + vy * vy + vz * vz
    t = -(rx * vx + ry * vy + rz * vz) / vv if vv > 1e-12 else 0.0
    t = min(max(t, 0.0), horizon_s)
    gx, gy, gz = rx + vx * t, ry + vy * t, rz + vz * t
    return t, np.sqrt(gx * gx + gy * gy + gz * gz)


def _approach_loop(pos, vel, own, present, j, mine, horizon_s, t_out, d_out):  # pragma: no cover - compiled
    """Compiled body of :func:`closest_approach`: ``t_out, d_out (R, K)``."""
    for i in range(own.shape[0]):
        m = own[i]
        for k in range(j.shape[1]):
            if not present[i, k]:
                t_out[i, k] = 0.0
                d_out[i, k] = np.inf
                continue
            n = j[i, k]
            t_out[i, k], d_out[i, k] = _pair_closest(pos[n, 0] - pos[m, 0], pos[n, 1] - pos[m, 1], pos[n, 2] - pos[m, 2],
                                                     vel[n, 0] - mine[i, 0], vel[n, 1] - mine[i, 1],
                                                     vel[n, 2] - mine[i, 2], horizon_s)


def closest_approach(pos_m: np.ndarray, vel_mps: np.ndarray, idx: np.ndarray, present: np.ndarray,
                     horizon_s: float, rows: np.ndarray | None = None,
                     own_vel_mps: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Time and distance of the closest approach to each listed neighbour (one compiled pass,
    equal to :func:`closest_approach_reference`, whose docstring has the parameters).

    :return: ``t_star_s (R, K)`` in [0, T_h] (0 where absent) and ``miss_m (R, K)`` (inf where absent).
    """
    if _approach_kernel is None:
        return closest_approach_reference(pos_m, vel_mps, idx, present, horizon_s, rows, own_vel_mps)
    pos, vel, own, present, j = _listed_pairs(pos_m, vel_mps, idx, present, rows)
    mine = vel[own] if own_vel_mps is None else np.asarray(own_vel_mps, dtype=np.float64)
    t_out, d_out = np.empty(j.shape), np.empty(j.shape)
    c = np.ascontiguousarray
    _approach_kernel(c(pos), c(vel), c(own, dtype=np.int64), c(present), c(j, dtype=np.int64), c(mine),
                     float(horizon_s), t_out, d_out)
    return t_out, d_out


def closest_approach_reference(pos_m: np.ndarray, vel_mps: np.ndarray, idx: np.ndarray, present: np.ndarray,
                     horizon_s: float, rows: np.ndarray | None = None,
                     own_vel_mps: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Reference form of :func:`closest_approach` (numpy; the compiled pass is tested equal to it).

    Time and distance of the closest approach to each listed neighbour.

    :param pos_m: ``(M, 3)`` positions [m]; :param vel_mps: ``(M, 3)`` velocities [m/s].
    :param idx: ``(M, K)`` neighbour indices (-1: none); :param present: ``(M, K)`` bool, the
        neighbour is observed (within the sensing range).
    :param horizon_s: T_h [s]; 0 gives t* = 0 and d* = the distance now.
    :param rows: only these UAVs ``(R,)`` (``idx``/``present`` still ``(M, K)``).
    :param own_vel_mps: ``(R, 3)`` the velocity the UAV itself is assumed to fly (e.g. the
        set-point of the primitive it chose) instead of its own row of ``vel_mps``.
    :return: ``t_star_s (R, K)`` in [0, T_h] (0 where absent) and ``miss_m (R, K)`` (inf where absent).
    """
    pos, vel, own, present, j = _listed_pairs(pos_m, vel_mps, idx, present, rows)
    r = pos[j] - pos[own, None, :]
    mine = vel[own] if own_vel_mps is None else np.asarray(own_vel_mps, dtype=np.float64)
    v = np.where(present[:, :, None], vel[j] - mine[:, None, :], 0.0)
    t, miss = _closest(r, v, horizon_s)
    return np.where(present, t, 0.0), np.where(present, miss, np.inf)


def _clearance_loop(pos, vel, own, present, j, vp, horizon_s, out):  # pragma: no cover - compiled
    """Compiled body of :func:`primitive_clearance`: ``out (R, P)`` [m] (inf: no neighbour)."""
    for i in range(own.shape[0]):
        m = own[i]
        for p in range(vp.shape[0]):
            best = np.inf
            for k in range(j.shape[1]):
                if not present[i, k]:
                    continue
                n = j[i, k]
                _, d = _pair_closest(pos[n, 0] - pos[m, 0], pos[n, 1] - pos[m, 1], pos[n, 2] - pos[m, 2],
                                     vel[n, 0] - vp[p, 0], vel[n, 1] - vp[p, 1], vel[n, 2] - vp[p, 2], horizon_s)
                if d < best:
                    best = d
            out[i, p] = best


try:
    from numba import njit

    _pair_closest = njit(cache=True, inline="always")(_pair_closest)  # bound before the loops compile
    _clearance_kernel = njit(cache=True)(_clearance_loop)
    _approach_kernel = njit(cache=True)(_approach_loop)
except ImportError:  # numba is a dependency; the references serve without it
    _clearance_kernel = _approach_kernel = None


def primitive_clearance(pos_m: np.ndarray, vel_mps: np.ndarray, idx: np.ndarray, present: np.ndarray,
                        primitive_velocity_mps: np.ndarray, horizon_s: float,
                        rows: np.ndarray | None = None) -> np.ndarray:
    """``(R, P)`` smallest predicted closest approach [m] to an observed neighbour over T_h if
    the UAV flew primitive p's set-point velocity and every neighbour kept its velocity
    (inf when no neighbour is observed): the separation rule of ``method=scripted`` and of the
    shield, as numbers the policy can read instead of a rule that overrides it.

    One compiled pass over (UAV, primitive, neighbour), equal to
    :func:`primitive_clearance_reference` (the numpy form: one (R, P, K, 3) array, ~20x slower
    at M = 1000).

    :param primitive_velocity_mps: ``(P, 3)`` set-point velocities [m/s]; other parameters as
        :func:`closest_approach`.
    """
    if _clearance_kernel is None:
        return primitive_clearance_reference(pos_m, vel_mps, idx, present, primitive_velocity_mps, horizon_s,
                                             rows)
    pos, vel, own, present, j = _listed_pairs(pos_m, vel_mps, idx, present, rows)
    vp = np.ascontiguousarray(primitive_velocity_mps, dtype=np.float64)
    out = np.empty((own.shape[0], vp.shape[0]))
    c = np.ascontiguousarray
    _clearance_kernel(c(pos), c(vel), c(own, dtype=np.int64), c(present), c(j, dtype=np.int64), vp,
                      float(horizon_s), out)
    return out


def primitive_clearance_reference(pos_m: np.ndarray, vel_mps: np.ndarray, idx: np.ndarray,
                                  present: np.ndarray, primitive_velocity_mps: np.ndarray, horizon_s: float,
                                  rows: np.ndarray | None = None) -> np.ndarray:
    """Reference form of :func:`primitive_clearance` (one (R, P, K, 3) array of relative
    velocities; the fast path is tested equal to it).

    ``(R, P)`` smallest predicted closest approach [m] to an observed neighbour over T_h if
    the UAV flew primitive p's set-point velocity and every neighbour kept its velocity
    (inf when no neighbour is observed): the separation rule of ``method=scripted`` and of the
    shield, as numbers the policy can read instead of a rule that overrides it.

    :param primitive_velocity_mps: ``(P, 3)`` set-point velocities [m/s]; other parameters as
        :func:`closest_approach`.
    """
    pos, vel, own, present, j = _listed_pairs(pos_m, vel_mps, idx, present, rows)
    vp = np.asarray(primitive_velocity_mps, dtype=np.float64)
    r = (pos[j] - pos[own, None, :])[:, None, :, :]  # (R, 1, K, 3)
    v = vel[j][:, None, :, :] - vp[None, :, None, :]  # (R, P, K, 3): neighbour minus own set-point
    _, miss = _closest(np.broadcast_to(r, v.shape), v, horizon_s)
    miss = np.where(present[:, None, :], miss, np.inf)
    return miss.min(axis=2) if miss.shape[2] else np.full(miss.shape[:2], np.inf)


def approach_danger(t_star_s: np.ndarray, miss_m: np.ndarray, reach_m: float, horizon_s: float) -> np.ndarray:
    """``(…, K) -> (…,)`` danger in [0, 1] of the most dangerous neighbour:
    ``max_j (1 - d*_j / reach)+ (1 - t*_j / T_h)``.

    With T_h = 0 (or a neighbour at its closest now, t* = 0) it is the depth into the Warning
    zone ``(1 - d / reach)+`` of ``RewardModel.proximity``; a collision course 1 s ahead of a
    2 s horizon counts half of the same miss distance reached now.
    """
    depth = np.clip(1.0 - np.asarray(miss_m, dtype=np.float64) / float(reach_m), 0.0, 1.0)
    if horizon_s > 0.0:
        depth = depth * (1.0 - np.asarray(t_star_s, dtype=np.float64) / float(horizon_s))
    if depth.shape[-1] == 0:
        return np.zeros(depth.shape[:-1])
    return depth.max(axis=-1)
