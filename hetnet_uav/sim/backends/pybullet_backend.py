"""``pybullet``: the swarm in a pybullet DIRECT world, per-rotor forces as gym-pybullet-drones' PYB mode.

Every UAV is our URDF (``physics.urdf``) loaded with ``URDF_USE_INERTIA_FROM_FILE``; its
massless fixed prop / centre-of-mass links are merged into the base
(``URDF_MERGE_FIXED_LINKS``: the same rigid body, about 8x cheaper to step). Each of the
``substeps`` pybullet steps of ``dt_s / substeps`` applies, per UAV, the force model of
:mod:`.base`:

- four rotor forces ``(0, 0, kf w_i^2 [+ ground effect])`` in the body frame at the rotor hubs
  ``Airframe.rotor_positions_m`` (gym-pybullet-drones applies the same forces to its prop
  links 0-3; at the hub position of a merged body pybullet adds the identical force and
  ``r_i x f_i`` torque), so roll/pitch torque comes from the lever arms;
- the yaw reaction torque ``km (-w0^2 + w1^2 - w2^2 + w3^2)`` about body z;
- rotor drag ``-c * (R^T v) * sum_i(2 pi w_i / 60)`` (body axes) at the centre of mass
  (applied as four equal shares at the hubs, which sum to the same force and, the hubs
  being symmetric about the centre of mass, no torque).

Ground effect and drag are recomputed from the pybullet state before every substep, as
``dyn`` does. Gravity is ``physics.gravity_mps2``. Differences to the pybullet defaults
that would otherwise make it disagree with ``dyn``: no ground plane and no collision
handling between UAVs (ground and separation are airspace events, detected by the swarm),
pybullet's default linear/angular damping (0.04) removed, its 100 m/s / 100 rad/s velocity
clamp lifted, sleeping disabled (a hovering body would otherwise be deactivated).
pybullet integrates semi-implicitly (``v += a h; x += v h``), ``dyn`` exactly for constant
acceleration: positions differ by ``(h / 2) (v(t) - v(0))`` (docs/modeling/sim_backends.md).

pybullet has no batched body API, so each substep issues its calls per UAV, driven by
``map()`` with positional arguments (keyword parsing costs about as much as the call);
all maths is vectorized numpy over the UAVs.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager
from functools import partial
from itertools import chain, repeat
from typing import Any

import numpy as np
import pybullet

from ..airframe import Airframe, resolve_urdf
from .base import RPM_TO_RADPS, PhysicsBackend, check_rpm, divergence_mask

#: pybullet clamps base velocities to this (m/s and rad/s); far above any flyable state,
#: so divergence is caught by ``base.divergence_mask``, not hidden by a clamp.
_MAX_COORDINATE_VELOCITY = 1.0e5

consume = partial(deque, maxlen=0)  # run an iterator for its side effects


def _rotmat_tensor() -> np.ndarray:
    """``T (16,9)`` with ``R(q).ravel() = (q q^T).ravel() @ T`` for unit ``q = [x,y,z,w]``.

    The rotation matrix is quadratic in the quaternion, so one matmul over all UAVs builds
    every ``R`` (4x cheaper than element-wise assembly at M = 30); same formula as
    :func:`.base.quat_to_rotmat`, with ``1 = |q|^2`` on the diagonal.
    """
    t = np.zeros((4, 4, 3, 3))
    x, y, z, w = range(4)
    terms = {
        (0, 0): [(1, w, w), (1, x, x), (-1, y, y), (-1, z, z)],
        (1, 1): [(1, w, w), (-1, x, x), (1, y, y), (-1, z, z)],
        (2, 2): [(1, w, w), (-1, x, x), (-1, y, y), (1, z, z)],
        (0, 1): [(2, x, y), (-2, z, w)], (0, 2): [(2, x, z), (2, y, w)],
        (1, 0): [(2, x, y), (2, z, w)], (1, 2): [(2, y, z), (-2, x, w)],
        (2, 0): [(2, x, z), (-2, y, w)], (2, 1): [(2, y, z), (2, x, w)],
    }
    for (i, j), cab in terms.items():
        for c, a, b in cab:
            t[a, b, i, j] += c
    return t.reshape(16, 9)


_ROT_T = _rotmat_tensor()


def rotmat(quat_xyzw: np.ndarray) -> np.ndarray:
    """Body-to-world rotation matrices ``(k,3,3)`` of unit quaternions ``(k,4)`` [x,y,z,w]."""
    qq = (quat_xyzw[:, :, None] * quat_xyzw[:, None, :]).reshape(-1, 16)
    return (qq @ _ROT_T).reshape(-1, 3, 3)


@contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence C-level prints on fd 1 (pybullet's URDF merge chatter)."""
    try:
        sys.stdout.flush()
    except (AttributeError, OSError, ValueError):
        pass
    try:
        saved = os.dup(1)
    except OSError:  # no fd 1 at all
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


class PyBulletBackend(PhysicsBackend):
    """All M UAVs as rigid bodies in one pybullet DIRECT client (one client per instance).

    :param physics_cfg: the ``physics`` config node (``urdf``, ``dt_s``, ``substeps``,
        ``gravity_mps2``, ``drag``, ``ground_effect``)
    :param airframe: the :class:`~hetnet_uav.sim.airframe.Airframe` parsed from the same URDF
    :param num_uavs: M
    """

    name = "pybullet"

    def __init__(self, physics_cfg: Any, airframe: Airframe, num_uavs: int):
        super().__init__(physics_cfg, airframe, num_uavs)
        p = pybullet
        self._closed = True
        self._client = p.connect(p.DIRECT)
        if self._client < 0:
            raise RuntimeError("physics.backend=pybullet: could not open a pybullet DIRECT client")
        self._closed = False
        cid = self._client
        p.resetSimulation(physicsClientId=cid)
        p.setGravity(0.0, 0.0, -self.gravity_mps2, physicsClientId=cid)
        p.setTimeStep(self.sub_dt_s, physicsClientId=cid)
        p.setPhysicsEngineParameter(numSubSteps=0, physicsClientId=cid)
        urdf = str(resolve_urdf(airframe.urdf_path or str(physics_cfg.urdf)))
        flags = p.URDF_USE_INERTIA_FROM_FILE | p.URDF_MERGE_FIXED_LINKS
        with _quiet_stdout():
            ids = [p.loadURDF(urdf, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], flags=flags, physicsClientId=cid)
                   for _ in range(self.num_uavs)]
        for b in ids:
            p.changeDynamics(b, -1, linearDamping=0.0, angularDamping=0.0,
                             maxJointVelocity=_MAX_COORDINATE_VELOCITY,
                             activationState=p.ACTIVATION_STATE_DISABLE_SLEEPING, physicsClientId=cid)
            for link in range(-1, p.getNumJoints(b, physicsClientId=cid)):
                p.setCollisionFilterGroupMask(b, link, 0, 0, physicsClientId=cid)
        self._ids = ids
        self._check_body(ids[0])
        # constants of the substep loop
        self._hubs4 = airframe.rotor_positions_m.tolist() * self.num_uavs  # (4M,3) body frame, m
        self._ids4 = [b for b in ids for _ in range(4)]
        self._rotor_xy_t = airframe.rotor_positions_m[:, :2].T.copy()  # (2,4) m
        # drag acts at the centre of mass; with hubs symmetric about it (sum r_i = 0, the X
        # layout) it can ride on the rotor forces as four equal shares, one call fewer per UAV
        self._fold_drag = bool(np.abs(airframe.rotor_positions_m.sum(axis=0)).max() < 1e-12)
        self._max_rpm = airframe.max_rpm
        self._write_all()

    # ---- setup helpers -------------------------------------------------------------------
    def _check_body(self, body: int) -> None:
        """pybullet's mass / inertia / COM must be the airframe's (one source of truth)."""
        info = pybullet.getDynamicsInfo(body, -1, physicsClientId=self._client)
        mass, inertia, com = info[0], np.array(info[2]), np.array(info[3])
        af = self.airframe
        if not (np.isclose(mass, af.mass_kg, rtol=1e-9) and np.allclose(inertia, af.inertia_kgm2, rtol=1e-9)
                and np.allclose(com, 0.0, atol=1e-12)):
            raise ValueError(f"physics.urdf: pybullet loaded mass {mass} kg, inertia {inertia.tolist()}, "
                             f"COM offset {com.tolist()}; the airframe says {af.mass_kg} kg, "
                             f"{af.inertia_kgm2.tolist()}, COM at the base origin")

    def _write(self, idx: np.ndarray) -> None:
        """Push the cached state of UAVs ``idx`` into pybullet (angular velocity to world frame)."""
        p, cid, ids = pybullet, self._client, self._ids
        omega_world = np.einsum("kij,kj->ki", rotmat(self.quat_xyzw[idx]), self.rates_rps[idx])
        for i, pos, q, v, w in zip(idx.tolist(), self.pos_m[idx].tolist(), self.quat_xyzw[idx].tolist(),
                                   self.vel_mps[idx].tolist(), omega_world.tolist()):
            p.resetBasePositionAndOrientation(ids[i], pos, q, cid)
            p.resetBaseVelocity(ids[i], v, w, cid)

    def _write_all(self) -> None:
        self._write(np.arange(self.num_uavs))

    def _read_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions ``(M,3)`` and quaternions ``(M,4)`` from pybullet."""
        calls = map(pybullet.getBasePositionAndOrientation, self._ids, repeat(self._client))
        a = np.fromiter(chain.from_iterable(chain.from_iterable(calls)), float, 7 * self.num_uavs)
        a = a.reshape(self.num_uavs, 7)
        return a[:, :3], a[:, 3:]

    def _read_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        """World-frame linear ``(M,3)`` and angular ``(M,3)`` velocities from pybullet."""
        calls = map(pybullet.getBaseVelocity, self._ids, repeat(self._client))
        a = np.fromiter(chain.from_iterable(chain.from_iterable(calls)), float, 6 * self.num_uavs)
        a = a.reshape(self.num_uavs, 6)
        return a[:, :3], a[:, 3:]

    # ---- interface -----------------------------------------------------------------------

    def step(self, rpm: np.ndarray) -> None:
        self.step_unchecked(check_rpm(rpm, self.num_uavs, self._max_rpm))

    def step_unchecked(self, rpm: np.ndarray) -> None:
        """:meth:`step` for an already valid float64 ``(M,4)`` in [0, max_rpm] (the controller's)."""
        self._require_open()
        self.rpm[:] = rpm
        rpm = self.rpm
        af = self.airframe
        rpm2 = rpm * rpm
        thrust0 = af.kf * rpm2  # (M,4) N, out of ground effect
        yaw = [[0.0, 0.0, tz] for tz in (af.km * (rpm2 @ af.yaw_torque_sign)).tolist()]  # N m, body z
        drag_gain = -af.drag_coeff * (rpm.sum(axis=1, keepdims=True) * RPM_TO_RADPS)  # (M,3) N/(m/s)
        ge_gain = thrust0 * (af.gnd_eff_coeff * (af.prop_radius_m / 4.0) ** 2)  # (M,4) N m^2
        rotor_xy = self._rotor_xy_t
        h_clip = af.gnd_eff_h_clip_m
        state_dependent = self.drag or self.ground_effect
        pos, quat, vel = self.pos_m, self.quat_xyzw, self.vel_mps
        x0 = self.pos_m.copy()

        p, cid, ids = pybullet, self._client, self._ids
        apply_force, apply_torque, link_frame = p.applyExternalForce, p.applyExternalTorque, p.LINK_FRAME
        ids4, hubs4 = self._ids4, self._hubs4
        origin = [0.0, 0.0, 0.0]
        fold_drag = self._fold_drag
        rotor_force = np.zeros((self.num_uavs, 4, 3))  # body frame, N
        rotor_force[:, :, 2] = thrust0
        drag_body = np.zeros((self.num_uavs, 3))
        for s in range(self.substeps):
            if state_dependent:
                if s > 0:
                    pos, quat = self._read_pose()
                    vel, _ = self._read_velocity()
                rot = rotmat(quat)
                thrust = thrust0
                if self.ground_effect:  # base.ground_effect_thrusts_n, per prop height
                    prop_h = np.maximum(pos[:, 2:3] + rot[:, 2, :2] @ rotor_xy, h_clip)
                    thrust = thrust0 + ge_gain / (prop_h * prop_h) * (rot[:, 2, 2:3] > 0.0)
                rotor_force[:, :, 2] = thrust
                if self.drag:  # base.drag_force_world_n, expressed in the body frame
                    drag_body = drag_gain * np.einsum("kji,kj->ki", rot, vel)
                    if fold_drag:  # a quarter at each hub: same force, sum_i r_i x d/4 = 0
                        rotor_force[:, :, :2] = 0.25 * drag_body[:, None, :2]
                        rotor_force[:, :, 2] += 0.25 * drag_body[:, 2:3]
            # map() drives the pybullet calls from C: no bytecode per call (~15 % faster)
            consume(map(apply_force, ids4, repeat(-1), rotor_force.reshape(-1, 3).tolist(), hubs4,
                        repeat(link_frame), repeat(cid)))
            if self.drag and not fold_drag:
                consume(map(apply_force, ids, repeat(-1), drag_body.tolist(), repeat(origin),
                            repeat(link_frame), repeat(cid)))
            consume(map(apply_torque, ids, repeat(-1), yaw, repeat(link_frame), repeat(cid)))
            p.stepSimulation(cid)
        self._read_all()
        self._reset_diverged(x0)

    def _read_all(self) -> None:
        """Refresh the state arrays from pybullet (body rates = R^T omega_world)."""
        pos, quat = self._read_pose()
        vel, omega = self._read_velocity()
        self.pos_m[:], self.quat_xyzw[:], self.vel_mps[:] = pos, quat, vel
        self.rates_rps[:] = np.einsum("kji,kj->ki", rotmat(quat), omega)

    def _reset_diverged(self, x0: np.ndarray) -> None:
        """Non-finite or absurd states go back to the pre-step position, level, at rest."""
        bad = divergence_mask(self.pos_m, self.vel_mps, self.rates_rps, self.quat_xyzw)
        self.diverged[:] = bad
        if bad.any():
            idx = np.flatnonzero(bad)
            self.pos_m[idx] = x0[idx]
            self.quat_xyzw[idx] = (0.0, 0.0, 0.0, 1.0)
            self.vel_mps[idx] = 0.0
            self.rates_rps[idx] = 0.0
            self._write(idx)

    def _require_open(self) -> None:
        if self._closed:
            raise RuntimeError("PyBulletBackend: step() after close()")

    def close(self) -> None:
        if not getattr(self, "_closed", True):
            self._closed = True
            try:
                pybullet.disconnect(physicsClientId=self._client)
            except pybullet.error:  # already gone (interpreter shutdown)
                pass

    def __del__(self) -> None:  # a forgotten close() must not leak a pybullet client
        with contextlib.suppress(Exception):  # best effort at interpreter shutdown
            self.close()


__all__ = ["PyBulletBackend"]
