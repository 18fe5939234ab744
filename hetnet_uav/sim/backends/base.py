"""The physics-backend interface and the force model every backend shares.

A backend integrates the rigid-body state of all M UAVs over one control period
``dt_s`` (``substeps`` internal steps), rotor speeds held constant. Frames: world
x east, y north, z up (m); body x forward, y left, z up; quaternions ``[x, y, z, w]``.
There is no ground plane: touching the ground is an event the swarm reports
(``z <= 0``), not a contact force.

Force model (per UAV, rotor i, rpm ``w_i``; gym-pybullet-drones conventions):

- thrust ``f_i = kf w_i^2`` along body z, plus ground effect
  ``kf w_i^2 * gnd_eff_coeff * (R_prop / (4 h_i))^2`` with the prop height ``h_i``
  clipped below at ``Airframe.gnd_eff_h_clip_m``, applied only while upright (body z up);
- torques ``tau_x = (f0 + f1 - f2 - f3) arm/sqrt2``, ``tau_y = (-f0 + f1 + f2 - f3) arm/sqrt2``,
  ``tau_z = km (-w0^2 + w1^2 - w2^2 + w3^2)``;
- rotor drag ``d = -R (c * (R^T v)) * sum_i(2 pi w_i / 60)``, ``c = (c_xy, c_xy, c_z)``
  (body axes; gym-pybullet-drones applies the same coefficients along world axes,
  which differs only when tilted);
- gravity ``-m g z``; Euler's equation ``J dw/dt = tau - w x J w`` for body rates.

The numpy functions below are the reference form of this model (batched over UAVs);
the ``dyn`` backend compiles the same equations with numba, the ``pybullet`` backend
applies them as per-rotor forces.
"""

from __future__ import annotations

import abc
import math
from typing import Any

import numpy as np

from ..airframe import Airframe

#: Above these a state is "diverged" (absurd for a 1.5 kg quadrotor): reset and reported.
DIVERGED_SPEED_MPS = 100.0
DIVERGED_RATE_RPS = 100.0
DIVERGED_POS_M = 1.0e6

RPM_TO_RADPS = 2.0 * math.pi / 60.0


# ---- reference force model (numpy, batched) ---------------------------------------------
def quat_to_rotmat(quat_xyzw: np.ndarray) -> np.ndarray:
    """Body-to-world rotation matrices ``(k,3,3)`` of unit quaternions ``(k,4)`` [x,y,z,w]."""
    x, y, z, w = (quat_xyzw[:, i] for i in range(4))
    r = np.empty((quat_xyzw.shape[0], 3, 3))
    r[:, 0, 0] = 1 - 2 * (y * y + z * z)
    r[:, 0, 1] = 2 * (x * y - z * w)
    r[:, 0, 2] = 2 * (x * z + y * w)
    r[:, 1, 0] = 2 * (x * y + z * w)
    r[:, 1, 1] = 1 - 2 * (x * x + z * z)
    r[:, 1, 2] = 2 * (y * z - x * w)
    r[:, 2, 0] = 2 * (x * z - y * w)
    r[:, 2, 1] = 2 * (y * z + x * w)
    r[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def rotor_thrusts_n(rpm: np.ndarray, af: Airframe) -> np.ndarray:
    """Thrust of each rotor ``(k,4)`` (N) out of ground effect."""
    return af.kf * rpm**2


def body_torques_nm(rpm: np.ndarray, af: Airframe) -> np.ndarray:
    """Body-frame torques ``(k,3)`` (N m) of rotor speeds ``(k,4)`` (rpm), X configuration."""
    f = af.kf * rpm**2
    l = af.arm_m / math.sqrt(2.0)
    tau = np.empty((rpm.shape[0], 3))
    tau[:, 0] = (f[:, 0] + f[:, 1] - f[:, 2] - f[:, 3]) * l
    tau[:, 1] = (-f[:, 0] + f[:, 1] + f[:, 2] - f[:, 3]) * l
    tau[:, 2] = af.km * (rpm**2 @ af.yaw_torque_sign)
    return tau


def drag_force_world_n(quat_xyzw: np.ndarray, vel_mps: np.ndarray, rpm: np.ndarray, af: Airframe) -> np.ndarray:
    """Rotor drag in the world frame ``(k,3)`` (N)."""
    rot = quat_to_rotmat(quat_xyzw)
    v_body = np.einsum("kji,kj->ki", rot, vel_mps)
    d_body = -af.drag_coeff * v_body * (rpm.sum(axis=1, keepdims=True) * RPM_TO_RADPS)
    return np.einsum("kij,kj->ki", rot, d_body)


def ground_effect_thrusts_n(pos_m: np.ndarray, quat_xyzw: np.ndarray, rpm: np.ndarray, af: Airframe) -> np.ndarray:
    """Extra thrust of each rotor from ground effect ``(k,4)`` (N), along body z."""
    rot = quat_to_rotmat(quat_xyzw)
    prop_h = pos_m[:, 2:3] + np.einsum("kj,ij->ki", rot[:, 2, :], af.rotor_positions_m)
    prop_h = np.maximum(prop_h, af.gnd_eff_h_clip_m)
    extra = af.kf * rpm**2 * af.gnd_eff_coeff * (af.prop_radius_m / (4.0 * prop_h)) ** 2
    upright = rot[:, 2, 2] > 0.0
    return extra * upright[:, None]


def divergence_mask(pos_m: np.ndarray, vel_mps: np.ndarray, rates_rps: np.ndarray,
                    quat_xyzw: np.ndarray) -> np.ndarray:
    """``(k,)`` True where the state is non-finite or absurd (see the DIVERGED_* limits)."""
    finite = (np.isfinite(pos_m).all(1) & np.isfinite(vel_mps).all(1) & np.isfinite(rates_rps).all(1)
              & np.isfinite(quat_xyzw).all(1))
    with np.errstate(invalid="ignore"):
        absurd = ((np.abs(pos_m) > DIVERGED_POS_M).any(1)
                  | ((vel_mps**2).sum(1) > DIVERGED_SPEED_MPS**2)
                  | ((rates_rps**2).sum(1) > DIVERGED_RATE_RPS**2))
    return ~finite | absurd


def check_rpm(rpm: Any, num_uavs: int, max_rpm: float) -> np.ndarray:
    """Validate a rotor command ``(M,4)`` and clip it to [0, max_rpm]; NaN is an error."""
    a = np.asarray(rpm, dtype=np.float64)
    if a.shape != (num_uavs, 4):
        raise ValueError(f"rpm: expected shape ({num_uavs}, 4), got {a.shape}")
    if not np.isfinite(a).all():
        bad = int(np.argwhere(~np.isfinite(a).all(1))[0, 0])
        raise ValueError(f"rpm: non-finite rotor command for UAV {bad}")
    return np.ascontiguousarray(np.clip(a, 0.0, max_rpm))


# ---- interface ---------------------------------------------------------------------------
class PhysicsBackend(abc.ABC):
    """Integrates the rigid-body state of ``num_uavs`` quadrotors.

    State arrays (read them, change them only through :meth:`set_state`):

    - ``pos_m (M,3)`` position (m), ``quat_xyzw (M,4)`` attitude,
      ``vel_mps (M,3)`` world-frame linear velocity (m/s),
      ``rates_rps (M,3)`` body-frame angular velocity (rad/s),
      ``rpm (M,4)`` rotor speeds of the last step (rpm);
    - ``diverged (M,) bool``: True for UAVs whose state became non-finite or absurd
      during the last :meth:`step`; the backend has reset those to a finite state
      (last finite position, level, at rest) so that no NaN leaks out.

    :param physics_cfg: the ``physics`` config node (``dt_s``, ``substeps``, ``drag``,
        ``ground_effect``, ``gravity_mps2``, ``use_numba``)
    :param airframe: the shared :class:`~hetnet_uav.sim.airframe.Airframe`
    :param num_uavs: M
    """

    name: str = "base"

    def __init__(self, physics_cfg: Any, airframe: Airframe, num_uavs: int):
        if int(num_uavs) < 1:
            raise ValueError(f"num_uavs={num_uavs}: must be >= 1")
        self.cfg = physics_cfg
        self.airframe = airframe
        self.num_uavs = int(num_uavs)
        self.dt_s = float(physics_cfg.dt_s)
        self.substeps = int(physics_cfg.substeps)
        self.sub_dt_s = self.dt_s / self.substeps
        self.gravity_mps2 = float(physics_cfg.gravity_mps2)
        self.drag = bool(physics_cfg.drag)
        self.ground_effect = bool(physics_cfg.ground_effect)
        m = self.num_uavs
        self.pos_m = np.zeros((m, 3))
        self.quat_xyzw = np.tile(np.array([0.0, 0.0, 0.0, 1.0]), (m, 1))
        self.vel_mps = np.zeros((m, 3))
        self.rates_rps = np.zeros((m, 3))
        self.rpm = np.zeros((m, 4))
        self.diverged = np.zeros(m, dtype=bool)

    def set_state(self, idx: np.ndarray, pos_m: np.ndarray, quat_xyzw: np.ndarray,
                  vel_mps: np.ndarray, rates_rps: np.ndarray) -> None:
        """Overwrite the state of UAVs ``idx (k,)`` (arrays ``(k,3)``/``(k,4)``)."""
        idx, p, q, v, w = self._as_state(idx, pos_m, quat_xyzw, vel_mps, rates_rps, self.num_uavs)
        self.pos_m[idx], self.quat_xyzw[idx], self.vel_mps[idx], self.rates_rps[idx] = p, q, v, w
        self.diverged[idx] = False
        self._write(idx)

    def _write(self, idx: np.ndarray) -> None:
        """Push the state of UAVs ``idx`` into an external engine (pybullet); none for ``dyn``."""

    @abc.abstractmethod
    def step(self, rpm: np.ndarray) -> None:
        """Advance one control period with rotor speeds ``rpm (M,4)`` held constant."""

    def close(self) -> None:
        """Release resources (pybullet clients and the like)."""

    # helpers for subclasses
    @staticmethod
    def _as_state(idx: Any, pos_m: Any, quat_xyzw: Any, vel_mps: Any, rates_rps: Any, num_uavs: int):
        """Validate set_state arguments; quaternions are normalized. Returns arrays."""
        idx = np.atleast_1d(np.asarray(idx, dtype=np.int64))
        k = idx.shape[0]
        if k and (idx.min() < 0 or idx.max() >= num_uavs):
            raise ValueError(f"idx: UAV indices must lie in [0, {num_uavs - 1}], got {idx.tolist()}")
        out = []
        for name, arr, n in (("pos_m", pos_m, 3), ("quat_xyzw", quat_xyzw, 4), ("vel_mps", vel_mps, 3),
                             ("rates_rps", rates_rps, 3)):
            a = np.asarray(arr, dtype=np.float64).reshape(k, n) if np.size(arr) == k * n else None
            if a is None:
                raise ValueError(f"{name}: expected shape ({k}, {n}), got {np.shape(arr)}")
            if not np.isfinite(a).all():
                raise ValueError(f"{name}: non-finite value for UAV(s) {idx.tolist()}")
            out.append(a)
        norm = np.linalg.norm(out[1], axis=1, keepdims=True)
        if (norm < 1e-9).any():
            raise ValueError("quat_xyzw: zero quaternion")
        out[1] = out[1] / norm
        return (idx, *out)
