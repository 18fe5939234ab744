"""Batched cascaded PID: world velocity command -> attitude -> rotor RPM.

Runs once per control period ``dt_s`` (20 Hz) for all UAVs at once; the RPM it returns
is held by the physics backend for the whole period. Per UAV:

1. velocity PI with drag feed-forward (m/s^2)::

       a = kp (v_cmd - v) + ki * int(v_cmd - v) dt + k_drag v_cmd + g e_z

   ``k_drag = c * sum(hover rotor speeds, rad/s) / m`` (1/s) is the linear rotor drag
   of the airframe at hover; the integral runs only while ``|v_cmd - v| < 1 m/s`` per axis and is clipped so that
   ``|ki int| <= 1 m/s^2`` (anti-windup);
   ``a_z`` is kept in ``[0.3 g, 0.9 T_max / m]`` and ``|a_xy| <= a_z tan(max_tilt)``.
2. thrust direction ``b3 = a / |a|``, heading held at yaw 0 (body x east); collective
   thrust ``T = m a . R e_z`` (projection on the current body z axis);
3. geometric attitude PD (Lee et al., 2010): ``e_R = vee(R_d^T R - R^T R_d) / 2``,
   ``tau = J (-att_kp e_R - att_kd w) + w x J w`` (gains in rad/s^2 per rad, per rad/s);
4. X mixer ``(T, tau) -> f_i``, ``f_i`` clipped to ``[0, kf max_rpm^2]``,
   ``rpm_i = sqrt(f_i / kf)``, hence always in ``[0, max_rpm]``.

The compiled kernel (numba) and the vectorized numpy form compute the same numbers.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .airframe import Airframe

try:
    from numba import njit
except ImportError:  # pragma: no cover
    njit = None

INTEGRAL_ACCEL_LIMIT_MPS2 = 1.0  # |ki * integral| bound (m/s^2)
INTEGRATE_BELOW_MPS = 1.0  # conditional integration (anti-windup): only near the set-point


def _gains(ctrl_cfg: Any, af: Airframe, gravity_mps2: float, dt_s: float) -> np.ndarray:
    """Flat float64 parameter vector for the compiled kernel (order matters)."""
    hover_w = 4.0 * af.hover_rpm * 2.0 * math.pi / 60.0
    k_drag = af.drag_coeff * hover_w / af.mass_kg
    ki = np.asarray(ctrl_cfg.vel_ki, dtype=float)
    i_lim = np.where(ki > 0, INTEGRAL_ACCEL_LIMIT_MPS2 / np.where(ki > 0, ki, 1.0), 0.0)
    return np.concatenate([
        np.asarray(ctrl_cfg.vel_kp, dtype=float), ki, i_lim,
        np.asarray(ctrl_cfg.att_kp, dtype=float), np.asarray(ctrl_cfg.att_kd, dtype=float), k_drag,
        [float(ctrl_cfg.max_tilt_rad), af.mass_kg, gravity_mps2, af.kf, af.km, af.arm_m / math.sqrt(2.0),
         af.ixx, af.iyy, af.izz, af.max_rpm, dt_s, af.max_thrust_n],
    ])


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
        r00 = 1 - 2 * (qy * qy + qz * qz)
        r01 = 2 * (qx * qy - qz * qw)
        r02 = 2 * (qx * qz + qy * qw)
        r10 = 2 * (qx * qy + qz * qw)
        r11 = 1 - 2 * (qx * qx + qz * qz)
        r12 = 2 * (qy * qz - qx * qw)
        r20 = 2 * (qx * qz - qy * qw)
        r21 = 2 * (qy * qz + qx * qw)
        r22 = 1 - 2 * (qx * qx + qy * qy)
        thrust = mass * (a[0] * r02 + a[1] * r12 + a[2] * r22)
        if thrust < 0.0:
            thrust = 0.0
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


_pid_kernel_jit = njit(cache=True)(_pid_kernel) if njit is not None else None


def pid_numpy(vel, quat, rates, v_cmd, integ, g, rpm_out) -> None:
    """The vectorized numpy form of :func:`_pid_kernel` (same arguments, in place)."""
    kp, ki, ilim, akp, akd, kdrag = g[0:3], g[3:6], g[6:9], g[9:12], g[12:15], g[15:18]
    tan_tilt = math.tan(g[18])
    mass, grav, kf, km, l = g[19], g[20], g[21], g[22], g[23]
    j, max_rpm, dt, t_max = g[24:27], g[27], g[28], g[29]
    e = v_cmd - vel
    integ[:] = np.clip(integ + np.where(np.abs(e) < INTEGRATE_BELOW_MPS, e * dt, 0.0), -ilim, ilim)
    a = kp * e + ki * integ + kdrag * v_cmd
    a[:, 2] = np.clip(a[:, 2] + grav, 0.3 * grav, 0.9 * t_max / mass)
    hxy = np.hypot(a[:, 0], a[:, 1])
    hmax = a[:, 2] * tan_tilt
    scale = np.where(hxy > hmax, hmax / np.where(hxy > 0, hxy, 1.0), 1.0)
    a[:, :2] *= scale[:, None]
    from .backends.base import quat_to_rotmat

    rot = quat_to_rotmat(quat)
    thrust = np.maximum(mass * np.einsum("ki,ki->k", a, rot[:, :, 2]), 0.0)
    b3 = a / np.linalg.norm(a, axis=1, keepdims=True)
    b2 = np.stack([np.zeros_like(b3[:, 0]), b3[:, 2], -b3[:, 1]], axis=1)
    b2 /= np.linalg.norm(b2, axis=1, keepdims=True)
    b1 = np.cross(b2, b3)
    rd = np.stack([b1, b2, b3], axis=2)  # columns b1 b2 b3
    em = np.einsum("kji,kjl->kil", rd, rot)  # R_d^T R
    e_r = 0.5 * np.stack([em[:, 2, 1] - em[:, 1, 2], em[:, 0, 2] - em[:, 2, 0], em[:, 1, 0] - em[:, 0, 1]], axis=1)
    tau = j * (-akp * e_r - akd * rates) + np.cross(rates, j * rates)
    mix = np.array([[1, 1, -1, -1], [1, 1, 1, 1], [1, -1, 1, -1], [1, -1, -1, 1]], dtype=float)  # rows: rotors
    u = np.stack([0.25 * thrust, 0.25 * tau[:, 0] / l, 0.25 * tau[:, 1] / l, 0.25 * tau[:, 2] * kf / km], axis=1)
    f = u @ mix.T
    f = np.clip(np.nan_to_num(f, nan=0.0), 0.0, kf * max_rpm * max_rpm)
    rpm_out[:] = np.sqrt(f / kf)


class CascadedPID:
    """The batched low-level controller of ``num_uavs`` UAVs.

    :param ctrl_cfg: ``physics.controller`` (gains, ``max_tilt_rad``)
    :param airframe: the shared airframe
    :param gravity_mps2: g (m/s^2)
    :param dt_s: control period (s)
    :param num_uavs: M
    :param use_numba: compiled kernel (True) or vectorized numpy (False)
    """

    def __init__(self, ctrl_cfg: Any, airframe: Airframe, gravity_mps2: float, dt_s: float, num_uavs: int,
                 use_numba: bool = True):
        self.airframe = airframe
        self.num_uavs = int(num_uavs)
        self.use_numba = bool(use_numba) and _pid_kernel_jit is not None
        self._g = _gains(ctrl_cfg, airframe, gravity_mps2, dt_s)
        self.integral = np.zeros((self.num_uavs, 3))  # int(v_cmd - v) dt, (M,3) (m)
        self.rpm = np.zeros((self.num_uavs, 4))

    def reset(self, idx: np.ndarray | None = None) -> None:
        """Clear the velocity integral of UAVs ``idx`` (all if None)."""
        if idx is None:
            self.integral[:] = 0.0
        else:
            self.integral[idx] = 0.0

    def __call__(self, vel_mps: np.ndarray, quat_xyzw: np.ndarray, rates_rps: np.ndarray,
                 v_cmd_mps: np.ndarray) -> np.ndarray:
        """Rotor speeds ``(M,4)`` (rpm, in [0, max_rpm]) tracking ``v_cmd_mps (M,3)``.

        The returned array is reused by the next call; copy it to keep it.
        """
        fn = _pid_kernel_jit if self.use_numba else pid_numpy
        fn(vel_mps, quat_xyzw, rates_rps, np.ascontiguousarray(v_cmd_mps, dtype=np.float64),
           self.integral, self._g, self.rpm)
        return self.rpm
