"""``dyn``: explicit rigid-body dynamics of all UAVs, compiled with numba.

Named after gym-pybullet-drones' ``Physics.DYN``; the force model is the one in
:mod:`.base`. Integration per substep ``h = dt_s / substeps`` (rotor speeds constant):

- translation (paper eqs. 4-5 with thrust along body z, drag and gravity):
  ``a = (R e_z sum_i f_i + d) / m - g e_z``, ``x += v h + a h^2 / 2``, ``v += a h``
  (exact for constant acceleration, so free fall matches ``z0 - g t^2/2`` to rounding);
- rotation: ``w += h J^-1 (tau - w x J w)`` (body rates), then the attitude is advanced
  by the exact rotation of ``w h`` (``q <- q * exp(w h / 2)``; the compiled kernel uses the
  Taylor series when ``|w| h / 2 < 0.1 rad``, absolute error < 3e-11), quaternion renormalized.

A non-finite or absurd state (see ``base.DIVERGED_*``) is reset to the last finite
position, level and at rest, and flagged in ``diverged``.
``physics.use_numba=false`` runs the same equations as vectorized numpy.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..airframe import Airframe
from ..kernels import dyn_kernel as _dyn_kernel_jit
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


def _params(af: Airframe, cfg: Any) -> np.ndarray:
    """Flat float64 parameter vector for the compiled kernel (order matters)."""
    return np.array([
        af.mass_kg, float(cfg.gravity_mps2), af.kf, af.km, af.arm_m / math.sqrt(2.0),
        af.ixx, af.iyy, af.izz, af.drag_coeff_xy, af.drag_coeff_z,
        1.0 if cfg.drag else 0.0, 1.0 if cfg.ground_effect else 0.0,
        af.gnd_eff_coeff, af.prop_radius_m, af.gnd_eff_h_clip_m,
        DIVERGED_SPEED_MPS, DIVERGED_RATE_RPS, DIVERGED_POS_M,
    ])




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
    """The numpy form of :func:`hetnet_uav.sim.kernels.dyn_kernel` (vectorized over UAVs), in place."""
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


__all__ = ["RPM_TO_RADPS", "DynBackend", "dyn_step_numpy"]
