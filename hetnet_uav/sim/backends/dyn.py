"""``dyn``: explicit rigid-body dynamics of all UAVs, compiled with numba.

Named after gym-pybullet-drones' ``Physics.DYN``; the force model is the one in
:mod:`.base`. Integration per substep ``h = dt_s / substeps`` (rotor speeds constant):

- translation (paper eqs. 4-5 with thrust along body z, drag and gravity):
  ``a = (R e_z sum_i f_i + d) / m - g e_z``, ``x += v h + a h^2 / 2``, ``v += a h``
  (exact for constant acceleration, so free fall matches ``z0 - g t^2/2`` to rounding);
- rotation: ``w += h J^-1 (tau - w x J w)`` (body rates), then the attitude is advanced
  by the exact rotation of ``w h`` (``q <- q * exp(w h / 2)``), quaternion renormalized.

A non-finite or absurd state (see ``base.DIVERGED_*``) is reset to the last finite
position, level and at rest, and flagged in ``diverged``.
``physics.use_numba=false`` runs the same equations as vectorized numpy.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..airframe import Airframe
from .base import (
    DIVERGED_POS_M,
    DIVERGED_RATE_RPS,
    DIVERGED_SPEED_MPS,
    RPM_TO_RADPS,
    PhysicsBackend,
    body_torques_nm,
    check_rpm,
    divergence_mask,
    drag_force_world_n,
    ground_effect_thrusts_n,
    quat_to_rotmat,
)

try:  # numba is a hard dependency, but keep the numpy path importable without it
    from numba import njit
except ImportError:  # pragma: no cover
    njit = None


def _params(af: Airframe, cfg: Any) -> np.ndarray:
    """Flat float64 parameter vector for the compiled kernel (order matters)."""
    return np.array([
        af.mass_kg, float(cfg.gravity_mps2), af.kf, af.km, af.arm_m / math.sqrt(2.0),
        af.ixx, af.iyy, af.izz, af.drag_coeff_xy, af.drag_coeff_z,
        1.0 if cfg.drag else 0.0, 1.0 if cfg.ground_effect else 0.0,
        af.gnd_eff_coeff, af.prop_radius_m, af.gnd_eff_h_clip_m,
        DIVERGED_SPEED_MPS, DIVERGED_RATE_RPS, DIVERGED_POS_M,
    ])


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
            r00 = 1 - 2 * (qy * qy + qz * qz)
            r01 = 2 * (qx * qy - qz * qw)
            r02 = 2 * (qx * qz + qy * qw)
            r10 = 2 * (qx * qy + qz * qw)
            r11 = 1 - 2 * (qx * qx + qz * qz)
            r12 = 2 * (qy * qz - qx * qw)
            r20 = 2 * (qx * qz - qy * qw)
            r21 = 2 * (qy * qz + qx * qw)
            r22 = 1 - 2 * (qx * qx + qy * qy)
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
            # q <- q * [sin(|w|h/2) w/|w|, cos(|w|h/2)]
            wn = math.sqrt(wx * wx + wy * wy + wz * wz)
            if wn > 1e-12:
                half = 0.5 * wn * h
                s = math.sin(half) / wn
                ex, ey, ez, ew = wx * s, wy * s, wz * s, math.cos(half)
                nx = qw * ex + qx * ew + qy * ez - qz * ey
                ny = qw * ey - qx * ez + qy * ew + qz * ex
                nz = qw * ez + qx * ey - qy * ex + qz * ew
                nw = qw * ew - qx * ex - qy * ey - qz * ez
                qn = math.sqrt(nx * nx + ny * ny + nz * nz + nw * nw)
                qx, qy, qz, qw = nx / qn, ny / qn, nz / qn, nw / qn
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


_dyn_kernel_jit = njit(cache=True)(_dyn_kernel) if njit is not None else None


def _quat_mul_exp(quat: np.ndarray, rates: np.ndarray, h: float) -> np.ndarray:
    """``q * exp(w h / 2)`` for batches ``(k,4)``, ``(k,3)``; renormalized."""
    wn = np.linalg.norm(rates, axis=1)
    half = 0.5 * wn * h
    s = np.where(wn > 1e-12, np.sin(half) / np.where(wn > 1e-12, wn, 1.0), 0.0)
    e = np.concatenate([rates * s[:, None], np.cos(half)[:, None]], axis=1)
    qx, qy, qz, qw = quat.T
    ex, ey, ez, ew = e.T
    out = np.stack([
        qw * ex + qx * ew + qy * ez - qz * ey,
        qw * ey - qx * ez + qy * ew + qz * ex,
        qw * ez + qx * ey - qy * ex + qz * ew,
        qw * ew - qx * ex - qy * ey - qz * ez,
    ], axis=1)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def dyn_step_numpy(pos, quat, vel, rates, rpm, n_sub: int, h: float, af: Airframe, cfg: Any,
                   diverged: np.ndarray) -> None:
    """The numpy form of :func:`_dyn_kernel` (vectorized over UAVs), in place."""
    g = float(cfg.gravity_mps2)
    x0 = pos.copy()
    p, q, v, w = pos.copy(), quat.copy(), vel.copy(), rates.copy()
    f = af.kf * rpm**2
    j = af.inertia_kgm2
    tz = body_torques_nm(rpm, af)[:, 2]
    with np.errstate(all="ignore"):
        for _ in range(n_sub):
            rot = quat_to_rotmat(q)
            t = f + (ground_effect_thrusts_n(p, q, rpm, af) if cfg.ground_effect else 0.0)
            l = af.arm_m / math.sqrt(2.0)
            tau = np.stack([(t[:, 0] + t[:, 1] - t[:, 2] - t[:, 3]) * l,
                            (-t[:, 0] + t[:, 1] + t[:, 2] - t[:, 3]) * l, tz], axis=1)
            force = rot[:, :, 2] * t.sum(1, keepdims=True)
            if cfg.drag:
                force = force + drag_force_world_n(q, v, rpm, af)
            a = force / af.mass_kg
            a[:, 2] -= g
            p = p + v * h + 0.5 * a * h * h
            v = v + a * h
            w = w + h * (tau - np.cross(w, w * j)) / j
            q = _quat_mul_exp(q, w, h)
        bad = divergence_mask(p, v, w, q)
    diverged[:] = bad
    p[bad] = x0[bad]
    q[bad] = (0.0, 0.0, 0.0, 1.0)
    v[bad] = 0.0
    w[bad] = 0.0
    pos[:], quat[:], vel[:], rates[:] = p, q, v, w


class DynBackend(PhysicsBackend):
    """Batched explicit rigid-body dynamics (numba; numpy if ``physics.use_numba=false``)."""

    name = "dyn"

    def __init__(self, physics_cfg: Any, airframe: Airframe, num_uavs: int):
        super().__init__(physics_cfg, airframe, num_uavs)
        self.use_numba = bool(physics_cfg.use_numba) and _dyn_kernel_jit is not None
        self._p = _params(airframe, physics_cfg)
        self._max_rpm = airframe.max_rpm

    def set_state(self, idx, pos_m, quat_xyzw, vel_mps, rates_rps) -> None:
        idx, p, q, v, w = self._as_state(idx, pos_m, quat_xyzw, vel_mps, rates_rps, self.num_uavs)
        self.pos_m[idx], self.quat_xyzw[idx], self.vel_mps[idx], self.rates_rps[idx] = p, q, v, w
        self.diverged[idx] = False

    def step(self, rpm: np.ndarray) -> None:
        rpm = check_rpm(rpm, self.num_uavs, self._max_rpm)
        self.step_unchecked(rpm)

    def step_unchecked(self, rpm: np.ndarray) -> None:
        """:meth:`step` for an already valid, C-contiguous float64 ``(M,4)`` in [0, max_rpm]."""
        self.rpm[:] = rpm
        if self.use_numba:
            _dyn_kernel_jit(self.pos_m, self.quat_xyzw, self.vel_mps, self.rates_rps, self.rpm,
                            self.substeps, self.sub_dt_s, self._p, self.diverged)
        else:
            dyn_step_numpy(self.pos_m, self.quat_xyzw, self.vel_mps, self.rates_rps, self.rpm,
                           self.substeps, self.sub_dt_s, self.airframe, self.cfg, self.diverged)


__all__ = ["DynBackend", "dyn_step_numpy", "RPM_TO_RADPS"]
