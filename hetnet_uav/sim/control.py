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

The compiled kernel (:func:`hetnet_uav.sim.kernels.pid_kernel`) and the vectorized numpy
form here compute the same numbers.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .airframe import Airframe
from .kernels import INTEGRATE_BELOW_MPS  # conditional integration (anti-windup): only near the set-point
from .kernels import pid_kernel as _pid_kernel_jit

INTEGRAL_ACCEL_LIMIT_MPS2 = 1.0  # |ki * integral| bound (m/s^2)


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




def pid_numpy(vel, quat, rates, v_cmd, integ, g, rpm_out) -> None:
    """The vectorized numpy form of :func:`hetnet_uav.sim.kernels.pid_kernel` (same arguments, in place)."""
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
