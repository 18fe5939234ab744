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


def _events_kernel(pos, quat, target, diverged, size, d_safe, cos_flip, radius, obs_min, obs_max,
                   flags, dist, pairs):  # pragma: no cover - compiled
    """Fill ``flags (M,7)`` = [separation, ground, oob, obstacle, flipped, crashed, reached],
    ``dist (M,)`` and ``pairs (M(M-1)/2, 2)``; return the number of violating pairs.

    Same definitions as the :class:`Airspace` methods (exact pairwise differences)."""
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
                flags[i, 0] = True
                flags[j, 0] = True
                pairs[n_pairs, 0] = i
                pairs[n_pairs, 1] = j
                n_pairs += 1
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
