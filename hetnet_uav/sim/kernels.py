"""The compiled (numba) kernels of the simulator, all in one source file.

Numba's on-disk cache is invalidated only when a kernel's *own* file changes, not when a
kernel it calls (in another file) does. Keeping every kernel, and the fused swarm step
that calls them, in this one module means any edit recompiles all of them.
Each kernel loops over UAVs in compiled code; the numpy forms live next to their users
(:mod:`.backends.dyn`, :mod:`.control`, :mod:`.airspace`) and are tested equal.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: :func:`knn_update` searches its re-searched rows over a cell list beyond this many rows
#: (a brute-force row costs M distances, a cell list about a few M once)
_KNN_AGAIN_GRID_FACTOR = 8

INTEGRATE_BELOW_MPS = 1.0  # conditional integration of the velocity PI (see control.py)


@njit(cache=True, inline="always")
def _rotmat(qx, qy, qz, qw):  # pragma: no cover - compiled
    """Body -> world rotation matrix of a unit quaternion [x, y, z, w], row-major (9 floats)."""
    return (1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw),
            2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw),
            2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy))


def _dyn_kernel(pos, quat, vel, rates, rpm, n_sub, h, p, diverged):  # pragma: no cover - compiled
    """Advance every UAV ``n_sub`` substeps of ``h`` s in place (loop compiled by numba)."""
    mass, g, kf, km, l = p[0], p[1], p[2], p[3], p[4]
    ixx, iyy, izz, cdxy, cdz = p[5], p[6], p[7], p[8], p[9]
    drag_on, ge_on, ge_c, prop_r, h_clip = p[10], p[11], p[12], p[13], p[14]
    v_max, w_max, x_max = p[15], p[16], p[17]
    for m in range(pos.shape[0]):
        px, py, pz = pos[m, 0], pos[m, 1], pos[m, 2]
        qx, qy, qz, qw = quat[m, 0], quat[m, 1], quat[m, 2], quat[m, 3]
        vx, vy, vz = vel[m, 0], vel[m, 1], vel[m, 2]
        wx, wy, wz = rates[m, 0], rates[m, 1], rates[m, 2]
        f0 = kf * rpm[m, 0] * rpm[m, 0]
        f1 = kf * rpm[m, 1] * rpm[m, 1]
        f2 = kf * rpm[m, 2] * rpm[m, 2]
        f3 = kf * rpm[m, 3] * rpm[m, 3]
        tz = (km / kf) * (-f0 + f1 - f2 + f3)
        wsum = (rpm[m, 0] + rpm[m, 1] + rpm[m, 2] + rpm[m, 3]) * (2.0 * math.pi / 60.0)
        for _ in range(n_sub):
            # rotation matrix (body -> world)
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rotmat(qx, qy, qz, qw)
            g0, g1, g2, g3 = 0.0, 0.0, 0.0, 0.0
            if ge_on > 0.0 and r22 > 0.0:
                # prop heights: hub (+-l, +-l, 0) in the body frame -> world z
                ua, ub = r20 * l, r21 * l
                h0 = max(pz + ua + ub, h_clip)
                h1 = max(pz - ua + ub, h_clip)
                h2 = max(pz - ua - ub, h_clip)
                h3 = max(pz + ua - ub, h_clip)
                c = ge_c * (0.25 * prop_r) ** 2
                g0 = f0 * c / (h0 * h0)
                g1 = f1 * c / (h1 * h1)
                g2 = f2 * c / (h2 * h2)
                g3 = f3 * c / (h3 * h3)
            t0, t1, t2, t3 = f0 + g0, f1 + g1, f2 + g2, f3 + g3
            thrust = t0 + t1 + t2 + t3
            tx = (t0 + t1 - t2 - t3) * l
            ty = (-t0 + t1 + t2 - t3) * l
            ax = r02 * thrust
            ay = r12 * thrust
            az = r22 * thrust
            if drag_on > 0.0:
                bx = r00 * vx + r10 * vy + r20 * vz  # body-frame velocity R^T v
                by = r01 * vx + r11 * vy + r21 * vz
                bz = r02 * vx + r12 * vy + r22 * vz
                dx, dy, dz = -cdxy * bx * wsum, -cdxy * by * wsum, -cdz * bz * wsum
                ax += r00 * dx + r01 * dy + r02 * dz
                ay += r10 * dx + r11 * dy + r12 * dz
                az += r20 * dx + r21 * dy + r22 * dz
            ax /= mass
            ay /= mass
            az = az / mass - g
            px += vx * h + 0.5 * ax * h * h
            py += vy * h + 0.5 * ay * h * h
            pz += vz * h + 0.5 * az * h * h
            vx += ax * h
            vy += ay * h
            vz += az * h
            # Euler's equation, body rates
            jwx, jwy, jwz = ixx * wx, iyy * wy, izz * wz
            cx = wy * jwz - wz * jwy
            cy = wz * jwx - wx * jwz
            cz = wx * jwy - wy * jwx
            wx += h * (tx - cx) / ixx
            wy += h * (ty - cy) / iyy
            wz += h * (tz - cz) / izz
            # q <- q * [sin(|w|h/2) w/|w|, cos(|w|h/2)]; for |w|h/2 < 0.1 rad by Taylor series
            # (truncation < 3e-11, below the float64 agreement with the numpy form)
            w2 = wx * wx + wy * wy + wz * wz
            if w2 > 1e-24:
                t2 = 0.25 * w2 * h * h  # (|w| h / 2)^2
                if t2 < 0.01:
                    s = 0.5 * h * (1.0 - t2 / 6.0 * (1.0 - t2 / 20.0))
                    cw = 1.0 - 0.5 * t2 * (1.0 - t2 / 12.0 * (1.0 - t2 / 30.0))
                else:
                    wn = math.sqrt(w2)
                    s = math.sin(0.5 * wn * h) / wn
                    cw = math.cos(0.5 * wn * h)
                ex, ey, ez, ew = wx * s, wy * s, wz * s, cw
                nx = qw * ex + qx * ew + qy * ez - qz * ey
                ny = qw * ey - qx * ez + qy * ew + qz * ex
                nz = qw * ez + qx * ey - qy * ex + qz * ew
                nw = qw * ew - qx * ex - qy * ey - qz * ez
                qi = 1.0 / math.sqrt(nx * nx + ny * ny + nz * nz + nw * nw)
                qx, qy, qz, qw = nx * qi, ny * qi, nz * qi, nw * qi
        finite = (math.isfinite(px) and math.isfinite(py) and math.isfinite(pz) and math.isfinite(vx)
                  and math.isfinite(vy) and math.isfinite(vz) and math.isfinite(wx) and math.isfinite(wy)
                  and math.isfinite(wz) and math.isfinite(qx) and math.isfinite(qy) and math.isfinite(qz)
                  and math.isfinite(qw))
        bad = (not finite or abs(px) > x_max or abs(py) > x_max or abs(pz) > x_max
               or vx * vx + vy * vy + vz * vz > v_max * v_max or wx * wx + wy * wy + wz * wz > w_max * w_max)
        diverged[m] = bad
        if bad:  # keep the pre-step position, level and at rest
            quat[m, 0], quat[m, 1], quat[m, 2], quat[m, 3] = 0.0, 0.0, 0.0, 1.0
            vel[m, 0], vel[m, 1], vel[m, 2] = 0.0, 0.0, 0.0
            rates[m, 0], rates[m, 1], rates[m, 2] = 0.0, 0.0, 0.0
            continue
        pos[m, 0], pos[m, 1], pos[m, 2] = px, py, pz
        quat[m, 0], quat[m, 1], quat[m, 2], quat[m, 3] = qx, qy, qz, qw
        vel[m, 0], vel[m, 1], vel[m, 2] = vx, vy, vz
        rates[m, 0], rates[m, 1], rates[m, 2] = wx, wy, wz


dyn_kernel = njit(cache=True, error_model="numpy")(_dyn_kernel)


def _pid_kernel(vel, quat, rates, v_cmd, integ, g, rpm_out):  # pragma: no cover - compiled
    """Cascaded PID for every UAV (loop compiled by numba); writes ``rpm_out``, updates ``integ``."""
    tan_tilt = math.tan(g[18])
    mass, grav, kf, km, l = g[19], g[20], g[21], g[22], g[23]
    ixx, iyy, izz, max_rpm, dt, t_max = g[24], g[25], g[26], g[27], g[28], g[29]
    f_max = kf * max_rpm * max_rpm
    a = np.empty(3)
    for m in range(vel.shape[0]):
        for k in range(3):
            e = v_cmd[m, k] - vel[m, k]
            ik = integ[m, k] + e * dt if abs(e) < INTEGRATE_BELOW_MPS else integ[m, k]
            lim = g[6 + k]
            if ik > lim:
                ik = lim
            elif ik < -lim:
                ik = -lim
            integ[m, k] = ik
            a[k] = g[k] * e + g[3 + k] * ik + g[15 + k] * v_cmd[m, k]
        a[2] += grav
        az_lo, az_hi = 0.3 * grav, 0.9 * t_max / mass
        if a[2] < az_lo:
            a[2] = az_lo
        elif a[2] > az_hi:
            a[2] = az_hi
        hxy = math.sqrt(a[0] * a[0] + a[1] * a[1])
        hmax = a[2] * tan_tilt
        if hxy > hmax:
            a[0] *= hmax / hxy
            a[1] *= hmax / hxy
        qx, qy, qz, qw = quat[m, 0], quat[m, 1], quat[m, 2], quat[m, 3]
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rotmat(qx, qy, qz, qw)
        thrust = mass * (a[0] * r02 + a[1] * r12 + a[2] * r22)
        thrust = max(thrust, 0.0)
        an = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
        b3x, b3y, b3z = a[0] / an, a[1] / an, a[2] / an
        # b2 = b3 x (1,0,0) normalized, b1 = b2 x b3
        b2x, b2y, b2z = 0.0, b3z, -b3y
        n2 = math.sqrt(b2y * b2y + b2z * b2z)
        b2y, b2z = b2y / n2, b2z / n2
        b1x = b2y * b3z - b2z * b3y
        b1y = b2z * b3x - b2x * b3z
        b1z = b2x * b3y - b2y * b3x
        # E = R_d^T R, e_R = vee(E - E^T) / 2
        e01 = b1x * r01 + b1y * r11 + b1z * r21
        e02 = b1x * r02 + b1y * r12 + b1z * r22
        e10 = b2x * r00 + b2y * r10 + b2z * r20
        e12 = b2x * r02 + b2y * r12 + b2z * r22
        e20 = b3x * r00 + b3y * r10 + b3z * r20
        e21 = b3x * r01 + b3y * r11 + b3z * r21
        erx = 0.5 * (e21 - e12)
        ery = 0.5 * (e02 - e20)
        erz = 0.5 * (e10 - e01)
        wx, wy, wz = rates[m, 0], rates[m, 1], rates[m, 2]
        tx = ixx * (-g[9] * erx - g[12] * wx) + (wy * izz * wz - wz * iyy * wy)
        ty = iyy * (-g[10] * ery - g[13] * wy) + (wz * ixx * wx - wx * izz * wz)
        tz = izz * (-g[11] * erz - g[14] * wz) + (wx * iyy * wy - wy * ixx * wx)
        # mixer: f = T/4 + tau_x/(4l) [+,+,-,-] + tau_y/(4l) [-,+,+,-] + tau_z kf/(4 km) [-,+,-,+]
        ct, cx, cy, cz = 0.25 * thrust, 0.25 * tx / l, 0.25 * ty / l, 0.25 * tz * kf / km
        fs = (ct + cx - cy - cz, ct + cx + cy + cz, ct - cx + cy - cz, ct - cx - cy + cz)
        for i in range(4):
            fi = fs[i]
            if not fi > 0.0:  # also catches NaN
                fi = 0.0
            elif fi > f_max:
                fi = f_max
            rpm_out[m, i] = math.sqrt(fi / kf)


pid_kernel = njit(cache=True, error_model="numpy")(_pid_kernel)


# ---- neighbour search: a uniform grid (cell list) ------------------------------------------
# Every O(M^2) pair loop of the swarm (separation events, mission spacing, K nearest
# neighbours for the observations) runs over a cell list above GRID_MIN_UAVS; below it the
# brute-force loops are faster than building the grid. Both give the same results.

GRID_MIN_UAVS = 64


@njit(cache=True)
def grid_build(pos, cell_m, max_cells):  # pragma: no cover - compiled
    """Cell list over the finite rows of ``pos (M, 3)`` [m].

    Cubic cells of edge ``h >= cell_m`` cover the bounding box of the finite points; ``h``
    grows until at most ``max_cells`` cells do (memory stays O(M) for spread-out swarms).
    :return: ``lo (3,)`` [m] corner, ``h`` [m], ``dims (3,)``, ``start (C + 1,)``, ``order (F,)``
        and ``cell (M,)``: the points of cell c are ``order[start[c]:start[c + 1]]`` in
        ascending index; ``cell[i] = -1`` for a row with a NaN / inf coordinate.
        Cell id = ``(ix * dims[1] + iy) * dims[2] + iz``.
    """
    m = pos.shape[0]
    lo = np.zeros(3)
    hi = np.zeros(3)
    first = True
    finite = np.zeros(m, dtype=np.bool_)
    for i in range(m):
        x, y, z = pos[i, 0], pos[i, 1], pos[i, 2]
        if math.isfinite(x) and math.isfinite(y) and math.isfinite(z):
            finite[i] = True
            if first:
                lo[0], lo[1], lo[2] = x, y, z
                hi[0], hi[1], hi[2] = x, y, z
                first = False
            else:
                lo[0], lo[1], lo[2] = min(lo[0], x), min(lo[1], y), min(lo[2], z)
                hi[0], hi[1], hi[2] = max(hi[0], x), max(hi[1], y), max(hi[2], z)
    h = cell_m
    dims = np.ones(3, dtype=np.int64)
    while True:
        total = 1.0
        for d in range(3):
            total *= math.floor((hi[d] - lo[d]) / h) + 1.0
        if total <= max_cells:
            break
        h *= max(1.05, (total / max_cells) ** (1.0 / 3.0))  # float product: no int overflow
    for d in range(3):
        dims[d] = math.floor((hi[d] - lo[d]) / h) + 1
    n_cells = dims[0] * dims[1] * dims[2]
    cell = np.full(m, -1, dtype=np.int64)
    start = np.zeros(n_cells + 1, dtype=np.int64)
    for i in range(m):
        if finite[i]:
            ix = min(int((pos[i, 0] - lo[0]) / h), dims[0] - 1)
            iy = min(int((pos[i, 1] - lo[1]) / h), dims[1] - 1)
            iz = min(int((pos[i, 2] - lo[2]) / h), dims[2] - 1)
            c = (ix * dims[1] + iy) * dims[2] + iz
            cell[i] = c
            start[c + 1] += 1
    for c in range(n_cells):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(start[n_cells], dtype=np.int64)
    for i in range(m):  # ascending i: every cell's list stays in index order
        c = cell[i]
        if c >= 0:
            order[fill[c]] = i
            fill[c] += 1
    return lo, h, dims, start, order, cell


@njit(cache=True, inline="always")
def hi_of(lo, h, dims):  # pragma: no cover - compiled
    """Upper corner [m] of a grid from :func:`grid_build`."""
    return lo + h * dims.astype(np.float64)


@njit(cache=True)
def sorted_positions(pos, order):  # pragma: no cover - compiled
    """``pos[order]`` as a contiguous ``(F, 3)`` copy: the scans then read memory in order."""
    sp = np.empty((order.shape[0], 3))
    for s in range(order.shape[0]):
        j = order[s]
        sp[s, 0], sp[s, 1], sp[s, 2] = pos[j, 0], pos[j, 1], pos[j, 2]
    return sp


@njit(cache=True, inline="always")
def _knn_scan(sp, order, s0, s1, i, px, py, pz, k, bi, bd):  # pragma: no cover - compiled
    """Offer the UAVs ``order[s0:s1]`` (but i) to the K-long list ``bi`` / ``bd``, kept in
    (distance, index) order: the order of a stable argsort over all UAVs."""
    last = k - 1
    for s in range(s0, s1):
        j = order[s]
        if j == i:
            continue
        dx = sp[s, 0] - px
        dy = sp[s, 1] - py
        dz = sp[s, 2] - pz
        dd = math.sqrt((dx * dx + dz * dz) + dy * dy)  # einsum's order: the numpy path's distances to the bit
        if dd < bd[last] or (dd == bd[last] and j < bi[last]):
            q = last
            while q > 0 and (dd < bd[q - 1] or (dd == bd[q - 1] and j < bi[q - 1])):
                bd[q] = bd[q - 1]
                bi[q] = bi[q - 1]
                q -= 1
            bd[q] = dd
            bi[q] = j


@njit(cache=True, inline="always")
def _grid_slack_m(lo, h, dims):  # pragma: no cover - compiled
    """Slack [m] for the rounding of a cell index (a point may sit an ulp outside its cell)."""
    return 1e-9 * h + 1e-15 * (max(np.abs(lo).max(), np.abs(hi_of(lo, h, dims)).max()))


@njit(cache=True, inline="always")
def _knn_rings(sp, order, start, lo, dims, h, slack_m, c, i, px, py, pz, k, bi, bd):  # pragma: no cover - compiled
    """Offer UAV i's grid neighbours to ``bi`` / ``bd`` ring by ring around its cell ``c``,
    until the K-th distance is below the distance from the UAV to the searched block's
    nearest face that has cells beyond it (at least ``r h``; ``k > 0``)."""
    nx, ny, nz = dims[0], dims[1], dims[2]
    iz = c % nz
    iy = (c // nz) % ny
    ix = c // (nz * ny)
    # distances [m] from the UAV to its own cell's faces, low and high side per axis
    fxl, fxh = px - (lo[0] + ix * h), (lo[0] + (ix + 1) * h) - px
    fyl, fyh = py - (lo[1] + iy * h), (lo[1] + (iy + 1) * h) - py
    fzl, fzh = pz - (lo[2] + iz * h), (lo[2] + (iz + 1) * h) - pz
    for r in range(max(nx, max(ny, nz))):
        for x in range(max(ix - r, 0), min(ix + r, nx - 1) + 1):
            edge_x = x == ix - r or x == ix + r
            for y in range(max(iy - r, 0), min(iy + r, ny - 1) + 1):
                col = (x * ny + y) * nz
                if edge_x or y == iy - r or y == iy + r:  # a whole z column of ring r: one run of order
                    _knn_scan(sp, order, start[col + max(iz - r, 0)], start[col + min(iz + r, nz - 1) + 1],
                              i, px, py, pz, k, bi, bd)
                else:  # inside the ring only its two z faces (r > 0 here)
                    if iz - r >= 0:
                        cc = col + iz - r
                        _knn_scan(sp, order, start[cc], start[cc + 1], i, px, py, pz, k, bi, bd)
                    if iz + r < nz:
                        cc = col + iz + r
                        _knn_scan(sp, order, start[cc], start[cc + 1], i, px, py, pz, k, bi, bd)
        # every unvisited cell lies beyond a face of the block (2r+1)^3 that has cells behind it
        rh = r * h
        bound = np.inf
        if ix - r > 0:
            bound = min(bound, fxl + rh)
        if ix + r < nx - 1:
            bound = min(bound, fxh + rh)
        if iy - r > 0:
            bound = min(bound, fyl + rh)
        if iy + r < ny - 1:
            bound = min(bound, fyh + rh)
        if iz - r > 0:
            bound = min(bound, fzl + rh)
        if iz + r < nz - 1:
            bound = min(bound, fzh + rh)
        if bound == np.inf or bd[k - 1] < bound - slack_m:
            break


@njit(cache=True)
def knn_grid(pos, k, nb_idx, nb_dist):  # pragma: no cover - compiled
    """The K nearest other UAVs of every UAV over a cell list, at any distance.

    The grid has about one UAV per cell of the swarm's bounding box (its edge follows the
    density, not the sensing range: in the congested corridor a 50 m cell holds hundreds of
    UAVs). Rings of cells around the UAV's cell are searched until the K-th distance is
    below the distance to the searched block's nearest inner face (at least ``r h``). Same result as the brute-force insertion search:
    nearest first, ties to the lower index, ``-1`` / ``inf`` when fewer than K other
    (finite) UAVs exist, no neighbours for a row with a NaN / inf coordinate.
    Writes ``nb_idx (M, K)``, ``nb_dist (M, K)`` [m].
    """
    m = pos.shape[0]
    lo, h, dims, start, order, cell = grid_build(pos, 1e-9, max(m, 1))
    sp = sorted_positions(pos, order)
    slack_m = _grid_slack_m(lo, h, dims)
    bi = np.empty(max(k, 1), dtype=np.int64)  # local lists: the compiler keeps them out of the output arrays
    bd = np.empty(max(k, 1))
    for i in range(m):  # rows with a NaN / inf coordinate (not in the grid) have no neighbours
        if cell[i] < 0:
            for q in range(k):
                nb_idx[i, q] = -1
                nb_dist[i, q] = np.inf
    for si in range(order.shape[0]):  # queries in cell order: neighbouring queries share cached cells
        i = order[si]
        for q in range(k):
            bi[q] = -1
            bd[q] = np.inf
        if k > 0:
            _knn_rings(sp, order, start, lo, dims, h, slack_m, cell[i], i, pos[i, 0], pos[i, 1], pos[i, 2], k, bi, bd)
        for q in range(k):
            nb_idx[i, q] = bi[q]
            nb_dist[i, q] = bd[q]


_KNN_WARM_MAX_CELLS = 2.0  # a warm bound beyond this many cell edges: the ring search instead


@njit(cache=True, inline="always")
def _knn_scan_within(sp, order, s0, s1, i, px, py, pz, k, bi, bd, lim_m, lim2_hi):  # pragma: no cover - compiled
    """:func:`_knn_scan` offering only the UAVs at most ``lim_m`` away (``lim2_hi``, a square
    safely above ``lim_m**2``, rejects most without the square root)."""
    last = k - 1
    for s in range(s0, s1):
        dx = sp[s, 0] - px
        dy = sp[s, 1] - py
        dz = sp[s, 2] - pz
        d2 = (dx * dx + dz * dz) + dy * dy  # einsum's order, as in _knn_scan
        if d2 > lim2_hi:
            continue
        dd = math.sqrt(d2)
        j = order[s]
        if dd > lim_m or j == i:
            continue
        # _knn_scan's insertion, written out: an inlined helper for it measured 25 % slower
        if dd < bd[last] or (dd == bd[last] and j < bi[last]):
            q = last
            while q > 0 and (dd < bd[q - 1] or (dd == bd[q - 1] and j < bi[q - 1])):
                bd[q] = bd[q - 1]
                bi[q] = bi[q - 1]
                q -= 1
            bd[q] = dd
            bi[q] = j


@njit(cache=True)
def knn_grid_warm(pos, k, nb_idx, nb_dist, prev_pos, prev_idx, prev_dist):  # pragma: no cover - compiled
    """:func:`knn_grid` (the same lists, bit for bit) warm-started from the last search:
    ``prev_idx`` / ``prev_dist (M, K)`` found at ``prev_pos (M, 3)`` [m].

    UAV i's K previous neighbours j are now at most ``lim_i = max_j (prev_dist_ij + |dp_i| +
    |dp_j|)`` away (``dp``: the moves since), so its K nearest lie within ``lim_i``: only the
    cells overlapping the box of half-width ``lim_i`` are scanned, and only UAVs within
    ``lim_i`` are offered. If K of them are found, no UAV outside can be nearer (the list is
    exact whatever the previous lists were); else, and when the bound is not finite or
    spans more than ``_KNN_WARM_MAX_CELLS`` cells, the ring search of :func:`knn_grid`. A
    step moves UAVs by a fraction of a cell, so the box is ~2 cells wide where the rings
    scan 3 to 5 (about half the time at M = 300 to 3000).
    """
    m = pos.shape[0]
    lo, h, dims, start, order, cell = grid_build(pos, 1e-9, max(m, 1))
    sp = sorted_positions(pos, order)
    slack_m = _grid_slack_m(lo, h, dims)
    nx, ny, nz = dims[0], dims[1], dims[2]
    moved_m = np.empty(m)
    for i in range(m):
        dx = pos[i, 0] - prev_pos[i, 0]
        dy = pos[i, 1] - prev_pos[i, 1]
        dz = pos[i, 2] - prev_pos[i, 2]
        moved_m[i] = math.sqrt(dx * dx + dy * dy + dz * dz)  # NaN for a non-finite row: no bound
    bi = np.empty(max(k, 1), dtype=np.int64)
    bd = np.empty(max(k, 1))
    for i in range(m):
        if cell[i] < 0:
            for q in range(k):
                nb_idx[i, q] = -1
                nb_dist[i, q] = np.inf
    for si in range(order.shape[0]):
        i = order[si]
        px, py, pz = pos[i, 0], pos[i, 1], pos[i, 2]
        for q in range(k):
            bi[q] = -1
            bd[q] = np.inf
        lim = 0.0
        for q in range(k):
            j = prev_idx[i, q]
            if j < 0 or j >= m:
                lim = np.inf
                break
            lim = max(lim, prev_dist[i, q] + moved_m[i] + moved_m[j])
        found = False
        if k > 0 and lim <= _KNN_WARM_MAX_CELLS * h:  # False for NaN
            lim = lim * (1.0 + 1e-12)  # the sum's rounding: else an unmoved pair may fall outside (a fallback)
            w = lim * (1.0 + 1e-9) + slack_m  # a UAV outside the box is farther than lim
            x0 = max(int(math.floor((px - w - lo[0]) / h)), 0)
            x1 = min(int(math.floor((px + w - lo[0]) / h)), nx - 1)
            y0 = max(int(math.floor((py - w - lo[1]) / h)), 0)
            y1 = min(int(math.floor((py + w - lo[1]) / h)), ny - 1)
            z0 = max(int(math.floor((pz - w - lo[2]) / h)), 0)
            z1 = min(int(math.floor((pz + w - lo[2]) / h)), nz - 1)
            lim2_hi = lim * lim * (1.0 + 1e-9)
            if z0 <= z1:
                for x in range(x0, x1 + 1):
                    for y in range(y0, y1 + 1):
                        col = (x * ny + y) * nz
                        _knn_scan_within(sp, order, start[col + z0], start[col + z1 + 1], i, px, py, pz, k, bi, bd,
                                         lim, lim2_hi)
            found = bd[k - 1] < np.inf
            if not found:
                for q in range(k):
                    bi[q] = -1
                    bd[q] = np.inf
        if k > 0 and not found:
            _knn_rings(sp, order, start, lo, dims, h, slack_m, cell[i], i, px, py, pz, k, bi, bd)
        for q in range(k):
            nb_idx[i, q] = bi[q]
            nb_dist[i, q] = bd[q]


@njit(cache=True)
def knn_update(pos, moved, nb_idx, nb_dist):  # pragma: no cover - compiled
    """Bring the K-nearest lists ``nb_idx`` / ``nb_dist (M, K)`` of :func:`knn_grid` up to
    date after the UAVs ``moved (k,)`` (and only they) changed position, in place.

    A row that listed a moved UAV, and every moved row, is searched again: over all UAVs
    (O(M) each) when they are few, over a new cell list (O(M) once, then O(1) each) when
    their brute-force cost would exceed ``_KNN_AGAIN_GRID_FACTOR`` M (many respawns a step
    in a crowded corridor: O(M k) would grow as M², since k grows with M). Any other row's
    K nearest are its old K nearest plus the moved UAVs at their new positions (its old list
    holds the K nearest of the unmoved UAVs), so only those k candidates are offered, and
    of them only the ones within the row's K-th distance in x (a binary search over the moved
    UAVs sorted by x: at M = 3000 a row meets about 0.3 of 17). Same result as a new search.
    """
    m, k = nb_idx.shape
    if k == 0:
        return
    is_moved = np.zeros(m, dtype=np.bool_)
    for q in range(moved.shape[0]):
        is_moved[moved[q]] = True
    bi = np.empty(k, dtype=np.int64)
    bd = np.empty(k)
    # the moved UAVs at their new positions, by ascending x (a non-finite one is never nearer
    # than a listed neighbour: its distance is NaN or inf)
    n_fin = 0
    fin = np.empty(moved.shape[0], dtype=np.int64)
    for q in range(moved.shape[0]):
        j = moved[q]
        if math.isfinite(pos[j, 0]) and math.isfinite(pos[j, 1]) and math.isfinite(pos[j, 2]):
            fin[n_fin] = j
            n_fin += 1
    fin = fin[:n_fin]
    by_x = fin[np.argsort(pos[fin, 0], kind="mergesort")]
    moved_pos = pos[by_x]
    moved_x = moved_pos[:, 0].copy()
    again_rows = np.empty(m, dtype=np.int64)
    n_again = 0
    for i in range(m):
        again = is_moved[i]
        for q in range(k):
            j = nb_idx[i, q]
            if j >= 0 and is_moved[j]:
                again = True
        if again:
            again_rows[n_again] = i
            n_again += 1
            continue
        px = pos[i, 0]
        if n_fin == 0 or not math.isfinite(px):
            continue  # nothing can enter (a non-finite row has no neighbours)
        for q in range(k):
            bi[q] = nb_idx[i, q]
            bd[q] = nb_dist[i, q]
        # offer only the moved UAVs within the K-th distance in x: the distance is at least
        # |dx| (the window's margin covers the rounding of the squares)
        w = bd[k - 1] * (1.0 + 1e-9) + 1e-300
        s0 = np.searchsorted(moved_x, px - w) if w < np.inf else 0
        s1 = np.searchsorted(moved_x, px + w, side="right") if w < np.inf else n_fin
        if s0 >= s1:
            continue
        _knn_scan(moved_pos, by_x, s0, s1, i, px, pos[i, 1], pos[i, 2], k, bi, bd)
        for q in range(k):
            nb_idx[i, q] = bi[q]
            nb_dist[i, q] = bd[q]
    if n_again == 0:
        return
    if n_again > _KNN_AGAIN_GRID_FACTOR:  # n_again * M brute-force pairs > factor * M: a cell list
        lo, h, dims, start, order, cell = grid_build(pos, 1e-9, max(m, 1))
        sp = sorted_positions(pos, order)
        slack_m = _grid_slack_m(lo, h, dims)
        for a in range(n_again):
            i = again_rows[a]
            for q in range(k):
                bi[q] = -1
                bd[q] = np.inf
            if cell[i] >= 0:  # a row with a NaN / inf coordinate has no neighbours
                _knn_rings(sp, order, start, lo, dims, h, slack_m, cell[i], i, pos[i, 0], pos[i, 1], pos[i, 2], k, bi, bd)
            for q in range(k):
                nb_idx[i, q] = bi[q]
                nb_dist[i, q] = bd[q]
        return
    every = np.arange(m)
    for a in range(n_again):  # search all UAVs, ascending index (the brute-force order)
        i = again_rows[a]
        for q in range(k):
            bi[q] = -1
            bd[q] = np.inf
        _knn_scan(pos, every, 0, m, i, pos[i, 0], pos[i, 1], pos[i, 2], k, bi, bd)
        for q in range(k):
            nb_idx[i, q] = bi[q]
            nb_dist[i, q] = bd[q]


@njit(cache=True)
def _record_pair(flags, pairs, n_pairs, i, j):  # pragma: no cover - compiled
    """Flag UAVs i and j as too close and store the pair if ``pairs`` has room; returns the
    pair count (called once per close pair, not per candidate, so the call costs nothing)."""
    flags[i, 0] = True
    flags[j, 0] = True
    if n_pairs < pairs.shape[0]:
        pairs[n_pairs, 0] = i
        pairs[n_pairs, 1] = j
    return n_pairs + 1


@njit(cache=True)
def separation_grid(pos, d_safe, flags, pairs):  # pragma: no cover - compiled
    """All pairs ``i < j`` closer than ``d_safe`` over a cell list of edge >= d_safe (a
    pair lies in adjacent cells). Sets ``flags[:, 0]``, writes the first ``len(pairs)`` pairs
    in the brute-force order (i, then j ascending) and returns the number of pairs (may
    exceed ``len(pairs)``: the caller then grows the buffer and calls again)."""
    m = pos.shape[0]
    _, _, dims, start, order, cell = grid_build(pos, d_safe * (1.0 + 1e-9), 2 * m + 64)
    sp = sorted_positions(pos, order)
    nx, ny, nz = dims[0], dims[1], dims[2]
    close = np.empty(m, dtype=np.int64)  # partners j > i of the current i
    n_pairs = 0
    for i in range(m):
        flags[i, 0] = False
    for i in range(m):
        c = cell[i]
        if c < 0:
            continue
        iz = c % nz
        iy = (c // nz) % ny
        ix = c // (nz * ny)
        px, py, pz = pos[i, 0], pos[i, 1], pos[i, 2]
        n_close = 0
        z0, z1 = max(iz - 1, 0), min(iz + 1, nz - 1) + 1
        for x in range(max(ix - 1, 0), min(ix + 1, nx - 1) + 1):
            for y in range(max(iy - 1, 0), min(iy + 1, ny - 1) + 1):
                col = (x * ny + y) * nz
                for s in range(start[col + z0], start[col + z1]):  # cells z0..z1-1 of a column: one run
                    j = order[s]
                    if j > i:
                        dx = px - sp[s, 0]
                        dy = py - sp[s, 1]
                        dz = pz - sp[s, 2]
                        if math.sqrt(dx * dx + dy * dy + dz * dz) < d_safe:
                            q = n_close  # insertion: partners in ascending j
                            while q > 0 and close[q - 1] > j:
                                close[q] = close[q - 1]
                                q -= 1
                            close[q] = j
                            n_close += 1
        for q in range(n_close):
            n_pairs = _record_pair(flags, pairs, n_pairs, i, close[q])
    return n_pairs


@njit(cache=True)
def spacing_grid(ref, d_safe):  # pragma: no cover - compiled
    """Cell list of ``ref (n, 3)`` for :func:`spaced_from`: ``(lo, h, dims, start, order, sorted ref)``."""
    lo, h, dims, start, order, _ = grid_build(ref, d_safe * (1.0 + 1e-9), 2 * ref.shape[0] + 64)
    return lo, h, dims, start, order, sorted_positions(ref, order)


@njit(cache=True)
def spaced_from(pts, lo, h, dims, start, order, sp, d_safe, earlier_only, ok):  # pragma: no cover - compiled
    """Clear ``ok[i]`` where point i lies closer than ``d_safe`` to a point of the cell list
    (:func:`spacing_grid`); with ``earlier_only`` the list is of ``pts`` itself and only
    points ``j < i`` count. Distances in the summation order of ``np.linalg.norm`` (another
    set) or of ``einsum`` (``pts`` itself), as in ``Airspace._spaced_dense``."""
    nx, ny, nz = dims[0], dims[1], dims[2]
    for i in range(pts.shape[0]):
        if not ok[i]:
            continue
        fx = math.floor((pts[i, 0] - lo[0]) / h)
        fy = math.floor((pts[i, 1] - lo[1]) / h)
        fz = math.floor((pts[i, 2] - lo[2]) / h)
        if not (-2.0 < fx < nx + 1.0 and -2.0 < fy < ny + 1.0 and -2.0 < fz < nz + 1.0):
            continue  # far outside the grid (or NaN): no point within d_safe
        ix, iy, iz = int(fx), int(fy), int(fz)
        z0, z1 = max(iz - 1, 0), min(iz + 1, nz - 1) + 1
        if z0 >= z1:
            continue
        for x in range(max(ix - 1, 0), min(ix + 1, nx - 1) + 1):
            for y in range(max(iy - 1, 0), min(iy + 1, ny - 1) + 1):
                col = (x * ny + y) * nz
                for s in range(start[col + z0], start[col + z1]):  # one run of order per column
                    if earlier_only and order[s] >= i:
                        continue
                    dx = pts[i, 0] - sp[s, 0]
                    dy = pts[i, 1] - sp[s, 1]
                    dz = pts[i, 2] - sp[s, 2]
                    d2 = (dx * dx + dz * dz) + dy * dy if earlier_only else dx * dx + dy * dy + dz * dz
                    if not (math.sqrt(d2) >= d_safe):
                        ok[i] = False
                        break


_SPACED_PAIRWISE_MAX = 64  # survivors checked pairwise against the earlier candidates; beyond: a cell list


@njit(cache=True)
def spaced_candidates(pts, placed, lo, h, dims, start, order, sp, d_safe, ok):  # pragma: no cover - compiled
    """``ok[i] &=``: candidate i keeps ``d_safe`` from the cell list of the flying UAVs
    (:func:`spacing_grid`), from every ``placed (p, 3)`` point and from every earlier
    candidate ``j < i`` (rejected ones too): ``Airspace._spaced_split``'s rule. A candidate
    already rejected on entry (``ok[i]`` False: its spawn failed) is not checked. The cell list
    goes first; its few survivors (a crowded corridor rejects most) are then checked
    pairwise, so no cell list of the candidates is built; beyond ``_SPACED_PAIRWISE_MAX``
    survivors (a sparse airspace) the earlier candidates are searched over a cell list. Distances in the summation orders of
    ``Airspace._spaced_dense`` (``np.linalg.norm`` for other sets, ``einsum`` among the candidates)."""
    n = pts.shape[0]
    spaced_from(pts, lo, h, dims, start, order, sp, d_safe, False, ok)
    survivors = 0
    for i in range(n):
        if not ok[i]:
            continue
        for q in range(placed.shape[0]):
            dx = pts[i, 0] - placed[q, 0]
            dy = pts[i, 1] - placed[q, 1]
            dz = pts[i, 2] - placed[q, 2]
            if not (math.sqrt(dx * dx + dy * dy + dz * dz) >= d_safe):
                ok[i] = False
                break
        if ok[i]:
            survivors += 1
    if survivors > _SPACED_PAIRWISE_MAX:  # many survivors (a sparse airspace): a cell list, not O(n^2)
        glo, gh, gdims, gstart, gorder, gsp = spacing_grid(pts, d_safe)
        spaced_from(pts, glo, gh, gdims, gstart, gorder, gsp, d_safe, True, ok)
        return
    for i in range(n):
        if not ok[i]:
            continue
        for j in range(i):
            dx = pts[i, 0] - pts[j, 0]
            dy = pts[i, 1] - pts[j, 1]
            dz = pts[i, 2] - pts[j, 2]
            if not (math.sqrt((dx * dx + dz * dz) + dy * dy) >= d_safe):
                ok[i] = False
                break


@njit(cache=True)
def corridor_candidates(u, lo, hi, min_dist_m, max_dist_m, obstacle_min_m, obstacle_max_m, spawn, target):  # pragma: no cover - compiled
    """Corridor mission candidates from the uniform draws ``u (8 n,)``, the arithmetic of
    ``Airspace._corridor_numpy`` to the bit: spawn ``lo + (hi - lo) u`` (draws 0..3n), a
    lateral/altitude target the same way (3n..6n), mission distance ``min + (max - min) u``
    (6n..7n), east if ``u < 0.5`` (7n..8n). Writes the accepted ``(spawn, target)`` pairs, in
    order, into the first rows of ``spawn`` / ``target (n, 3)`` [m]; returns their count."""
    n = spawn.shape[0]
    n_obs = obstacle_min_m.shape[0]
    cnt = 0
    for i in range(n):
        s0 = lo[0] + (hi[0] - lo[0]) * u[3 * i]
        s1 = lo[1] + (hi[1] - lo[1]) * u[3 * i + 1]
        s2 = lo[2] + (hi[2] - lo[2]) * u[3 * i + 2]
        t1 = lo[1] + (hi[1] - lo[1]) * u[3 * n + 3 * i + 1]
        t2 = lo[2] + (hi[2] - lo[2]) * u[3 * n + 3 * i + 2]
        a, b = t1 - s1, t2 - s2
        lateral = math.sqrt(a * a + b * b)
        dist = min_dist_m + (max_dist_m - min_dist_m) * u[6 * n + i]
        dx = math.sqrt(max(dist * dist - lateral * lateral, 0.0))
        t0 = s0 + dx if u[7 * n + i] < 0.5 else s0 + (-dx)
        if not (lo[0] <= t0 <= hi[0] and lo[1] <= t1 <= hi[1] and lo[2] <= t2 <= hi[2]):
            continue
        e0, e1, e2 = t0 - s0, t1 - s1, t2 - s2
        d = math.sqrt((e0 * e0 + e1 * e1) + e2 * e2)  # np.linalg.norm's order over 3 components
        if not (min_dist_m <= d <= max_dist_m):
            continue
        inside = False
        for o in range(n_obs):
            if ((obstacle_min_m[o, 0] <= s0 <= obstacle_max_m[o, 0] and obstacle_min_m[o, 1] <= s1 <= obstacle_max_m[o, 1]
                 and obstacle_min_m[o, 2] <= s2 <= obstacle_max_m[o, 2])
                    or (obstacle_min_m[o, 0] <= t0 <= obstacle_max_m[o, 0]
                        and obstacle_min_m[o, 1] <= t1 <= obstacle_max_m[o, 1]
                        and obstacle_min_m[o, 2] <= t2 <= obstacle_max_m[o, 2])):
                inside = True
                break
        if inside:
            continue
        spawn[cnt, 0], spawn[cnt, 1], spawn[cnt, 2] = s0, s1, s2
        target[cnt, 0], target[cnt, 1], target[cnt, 2] = t0, t1, t2
        cnt += 1
    return cnt


@njit(cache=True)
def spaced_grid(pts, avoid, d_safe, ok):  # pragma: no cover - compiled
    """``ok[i]``: point i keeps ``d_safe`` from every row of ``avoid`` and from every earlier
    point ``j < i`` of ``pts`` (the rule of ``Airspace._spaced``), over cell lists of edge >=
    d_safe. A non-finite ``avoid`` row rejects every point (its distances compare False)."""
    n = pts.shape[0]
    for i in range(n):
        ok[i] = True
    for a in range(avoid.shape[0]):
        if not (math.isfinite(avoid[a, 0]) and math.isfinite(avoid[a, 1]) and math.isfinite(avoid[a, 2])):
            for i in range(n):
                ok[i] = False
            return
    if avoid.shape[0]:
        lo, h, dims, start, order, sp = spacing_grid(avoid, d_safe)
        spaced_from(pts, lo, h, dims, start, order, sp, d_safe, False, ok)
    if n:
        lo, h, dims, start, order, sp = spacing_grid(pts, d_safe)
        spaced_from(pts, lo, h, dims, start, order, sp, d_safe, True, ok)


@njit(cache=True)
def separation_brute(pos, d_safe, flags, pairs):  # pragma: no cover - compiled
    """:func:`separation_grid` by the O(M^2) loop over all pairs (faster for small M)."""
    m_n = pos.shape[0]
    for m in range(m_n):
        flags[m, 0] = False
    n_pairs = 0
    for i in range(m_n):
        for j in range(i + 1, m_n):
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            dz = pos[i, 2] - pos[j, 2]
            if math.sqrt(dx * dx + dy * dy + dz * dz) < d_safe:
                n_pairs = _record_pair(flags, pairs, n_pairs, i, j)
    return n_pairs


def _events_kernel(pos, quat, target, diverged, size, d_safe, cos_flip, radius, obs_min, obs_max,
                   flags, dist, pairs):  # pragma: no cover - compiled
    """Fill ``flags (M,7)`` = [separation, ground, oob, obstacle, flipped, crashed, reached],
    ``dist (M,)`` and the first ``len(pairs)`` violating pairs; return the number of pairs
    (more than ``len(pairs)``: the caller grows the buffer and calls again).

    Same definitions as the :class:`Airspace` methods (exact pairwise differences); the
    pair search runs over a cell list from ``GRID_MIN_UAVS`` UAVs on."""
    m_n = pos.shape[0]
    if m_n >= GRID_MIN_UAVS:
        n_pairs = separation_grid(pos, d_safe, flags, pairs)
    else:
        n_pairs = separation_brute(pos, d_safe, flags, pairs)
    for m in range(m_n):
        x, y, z = pos[m, 0], pos[m, 1], pos[m, 2]
        flags[m, 1] = z <= 0.0
        flags[m, 2] = x < 0.0 or x > size[0] or y < 0.0 or y > size[1] or z > size[2]
        inside = False
        for b in range(obs_min.shape[0]):
            if (obs_min[b, 0] <= x <= obs_max[b, 0] and obs_min[b, 1] <= y <= obs_max[b, 1]
                    and obs_min[b, 2] <= z <= obs_max[b, 2]):
                inside = True
        flags[m, 3] = inside
        cos_tilt = 1.0 - 2.0 * (quat[m, 0] * quat[m, 0] + quat[m, 1] * quat[m, 1])
        flags[m, 4] = cos_tilt < cos_flip or diverged[m]
        flags[m, 5] = flags[m, 0] or flags[m, 1] or flags[m, 2] or flags[m, 3] or flags[m, 4]
        tx, ty, tz = x - target[m, 0], y - target[m, 1], z - target[m, 2]
        d = math.sqrt(tx * tx + ty * ty + tz * tz)
        dist[m] = d
        flags[m, 6] = d <= radius
    return n_pairs


events_kernel = njit(cache=True, error_model="numpy")(_events_kernel)


def _fused_step(ids, velocity_mode, vel_table, amot_table, hover_rpm, max_rpm, pos, quat, vel, rates, rpm, a_mot,
                integ, gains, n_sub, h, phys, diverged, target, size, d_safe, cos_flip, radius, obs_min, obs_max,
                flags, dist, pairs, v_cmd):  # pragma: no cover - compiled
    """One swarm step in one compiled call: primitives -> rpm (PID or pattern) -> a_mot ->
    dyn substeps -> events. Same kernels as the modular path; returns the number of
    separation pairs, or -1 for a primitive id out of range."""
    n_prim = vel_table.shape[0]
    for m in range(ids.shape[0]):
        if ids[m] < 0 or ids[m] >= n_prim:
            return -1
    if velocity_mode:
        for m in range(ids.shape[0]):
            for k in range(3):
                v_cmd[m, k] = vel_table[ids[m], k]
        pid_kernel(vel, quat, rates, v_cmd, integ, gains, rpm)
    else:
        for m in range(ids.shape[0]):
            for i in range(4):
                r = hover_rpm + amot_table[ids[m], i] * (max_rpm - hover_rpm)
                rpm[m, i] = min(max(r, 0.0), max_rpm)
    span = max_rpm - hover_rpm
    for m in range(ids.shape[0]):
        for i in range(4):
            a_mot[m, i] = min(max((rpm[m, i] - hover_rpm) / span, -1.0), 1.0)
    dyn_kernel(pos, quat, vel, rates, rpm, n_sub, h, phys, diverged)
    return events_kernel(pos, quat, target, diverged, size, d_safe, cos_flip, radius, obs_min, obs_max,
                         flags, dist, pairs)


fused_step = njit(cache=True, error_model="numpy")(_fused_step)

