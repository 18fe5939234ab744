"""The swarm as the environment sees it: M quadrotors, their missions and their events."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .airframe import Airframe
from .airspace import Airspace
from .backends import make_backend
from .backends.dyn import DynBackend
from .control import CascadedPID
from .kernels import events_kernel
from .kernels import fused_step as _fused_step_jit
from .primitives import PrimitiveTable

_LEVEL = np.array([0.0, 0.0, 0.0, 1.0])


@dataclass
class SimStep:
    """Outcome of one control step; arrays ``(M,)`` unless stated.

    :ivar a_mot: ``(M,4)`` normalized rotor command applied, in [-1, 1]
        (``(rpm - hover_rpm) / (max_rpm - hover_rpm)``, clipped)
    :ivar separation: some other UAV is closer than d_safe
    :ivar separation_pairs: ``(P,2)`` violating pairs ``i < j``
    :ivar ground: ``z <= 0``
    :ivar out_of_bounds: outside the airspace laterally or above it
    :ivar obstacle: inside a static obstacle box
    :ivar flipped: tilt beyond ``physics.flip_tilt_rad`` or the state diverged (reset)
    :ivar crashed: OR of the five events above
    :ivar dist_to_target_m: distance to the mission target (m)
    :ivar reached: ``dist_to_target_m <= scenario.target_radius_m``
    """

    a_mot: np.ndarray
    separation: np.ndarray
    separation_pairs: np.ndarray
    ground: np.ndarray
    out_of_bounds: np.ndarray
    obstacle: np.ndarray
    flipped: np.ndarray
    crashed: np.ndarray
    dist_to_target_m: np.ndarray
    reached: np.ndarray


def _readonly(a: np.ndarray) -> np.ndarray:
    v = a.view()
    v.flags.writeable = False
    return v


class QuadSwarm:
    """M quadrotors flying missions in the airspace, driven by motion primitives.

    :param physics_cfg: ``physics`` config node (backend, rates, airframe, controller)
    :param scenario_cfg: ``scenario`` config node (M, airspace, missions)
    :param seed: seed of the mission sampler; the same seed gives bit-identical runs
    """

    def __init__(self, physics_cfg: Any, scenario_cfg: Any, seed: int = 0):
        self.physics_cfg, self.scenario_cfg = physics_cfg, scenario_cfg
        self.num_uavs = int(scenario_cfg.num_uavs)
        self.dt_s = float(physics_cfg.dt_s)
        self.airframe = Airframe.from_config(physics_cfg)
        self.airspace = Airspace(scenario_cfg)
        self.primitives = PrimitiveTable(physics_cfg.controller)
        self.mode = self.primitives.mode
        self.backend = make_backend(physics_cfg, self.airframe, self.num_uavs)
        self.controller = CascadedPID(physics_cfg.controller, self.airframe, float(physics_cfg.gravity_mps2),
                                      self.dt_s, self.num_uavs, bool(physics_cfg.use_numba))
        self.target_radius_m = float(scenario_cfg.target_radius_m)
        self._cos_flip = math.cos(float(physics_cfg.flip_tilt_rad))
        self._fast_dyn = hasattr(self.backend, "step_unchecked")
        self._use_numba = bool(physics_cfg.use_numba) and events_kernel is not None
        m = self.num_uavs
        self._flags = np.zeros((m, 7), dtype=bool)
        self._dist = np.zeros(m)
        # separation pairs buffer: every pair for small M, else grown on demand (M(M-1)/2 rows
        # would be 800 MB at M = 10,000)
        self._pairs = np.zeros((min(m * (m - 1) // 2, max(4 * m, 8192)), 2), dtype=np.int64)
        self._v_cmd = np.zeros((m, 3))
        self._velocity_mode = self.mode == "velocity"
        self._hover_rpm, self._max_rpm = self.airframe.hover_rpm, self.airframe.max_rpm
        self._fused = (self._use_numba and _fused_step_jit is not None and isinstance(self.backend, DynBackend)
                       and self.backend.use_numba)
        if self._fused:  # one rpm buffer shared with the backend
            self._rpm = self.backend.rpm
            self._rpm[:] = self.airframe.hover_rpm
        self._target = np.zeros((m, 3))
        self._spawn = np.zeros((m, 3))
        self._a_mot = np.zeros((m, 4))
        self._rpm = np.full((m, 4), self.airframe.hover_rpm)  # replaced below if fused
        self._seed = int(seed)
        self.rng = np.random.default_rng(self._seed)
        self.step_count = 0
        self.reset(seed)

    # ---- read-only views ---------------------------------------------------------------------
    num_primitives = property(lambda self: len(self.primitives))
    primitive_names = property(lambda self: list(self.primitives.names))
    primitive_velocity_mps = property(lambda self: self.primitives.velocity_mps)  # (P, 3) set-points [m/s]
    pos_m = property(lambda self: _readonly(self.backend.pos_m))
    vel_mps = property(lambda self: _readonly(self.backend.vel_mps))
    quat_xyzw = property(lambda self: _readonly(self.backend.quat_xyzw))
    rates_rps = property(lambda self: _readonly(self.backend.rates_rps))
    rpm = property(lambda self: _readonly(self._rpm))
    a_mot = property(lambda self: _readonly(self._a_mot))
    target_m = property(lambda self: _readonly(self._target))
    spawn_m = property(lambda self: _readonly(self._spawn))

    # ---- episode control ---------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        """New missions for every UAV, hovering at its spawn. ``seed`` re-seeds the sampler."""
        if seed is not None:
            self.rng = np.random.default_rng(int(seed))
        spawn, target = self.airspace.sample_missions(self.rng, self.num_uavs)
        self._place(np.arange(self.num_uavs), spawn, target)
        self.step_count = 0

    def respawn(self, idx: Any) -> None:
        """New spawn and unique target for slots ``idx (k,)``, hovering; others keep flying.

        Spawns keep d_safe from every UAV still flying, targets from their targets.
        """
        idx = np.unique(np.atleast_1d(np.asarray(idx, dtype=np.int64)))
        if idx.size == 0:
            return
        if idx.min() < 0 or idx.max() >= self.num_uavs:
            raise ValueError(f"idx: UAV indices must lie in [0, {self.num_uavs - 1}], got {idx.tolist()}")
        others = np.ones(self.num_uavs, dtype=bool)
        others[idx] = False
        keep = np.flatnonzero(others)  # take() by index: a third of the cost of boolean rows at M = 3000
        spawn, target = self.airspace.sample_missions(self.rng, idx.size, self.backend.pos_m.take(keep, axis=0),
                                                      self._target.take(keep, axis=0))
        self._place(idx, spawn, target)

    def _place(self, idx: np.ndarray, spawn: np.ndarray, target: np.ndarray) -> None:
        k = idx.size
        self.backend.set_state(idx, spawn, np.tile(_LEVEL, (k, 1)), np.zeros((k, 3)), np.zeros((k, 3)))
        self._spawn[idx], self._target[idx] = spawn, target
        self._rpm[idx] = self.airframe.hover_rpm
        self._a_mot[idx] = 0.0
        self.controller.reset(idx)

    def set_state(self, idx: Any, pos_m: Any, quat_xyzw: Any = None, vel_mps: Any = None, rates_rps: Any = None,
                  target_m: Any = None) -> None:
        """Overwrite UAVs ``idx (k,)`` (crafted tests); omitted parts: level, at rest, same target."""
        idx = np.atleast_1d(np.asarray(idx, dtype=np.int64))
        k = idx.size
        quat_xyzw = np.tile(_LEVEL, (k, 1)) if quat_xyzw is None else quat_xyzw
        vel_mps = np.zeros((k, 3)) if vel_mps is None else vel_mps
        rates_rps = np.zeros((k, 3)) if rates_rps is None else rates_rps
        self.backend.set_state(idx, pos_m, quat_xyzw, vel_mps, rates_rps)
        if target_m is not None:
            self._target[idx] = np.asarray(target_m, dtype=float).reshape(k, 3)
        self.controller.reset(idx)

    # ---- one control step --------------------------------------------------------------------
    def command_rpm(self, primitive: Any) -> np.ndarray:
        """Rotor speeds ``(M,4)`` (rpm) the primitives ``(M,)`` ask for now (updates the PID state)."""
        ids = self.primitives.check(primitive, self.num_uavs)
        b = self.backend
        if self.mode == "velocity":
            return self.controller(b.vel_mps, b.quat_xyzw, b.rates_rps, self.primitives.velocity_mps[ids])
        return self.airframe.a_mot_to_rpm(self.primitives.a_mot[ids])

    def step(self, primitive: Any) -> SimStep:
        """Apply motion primitives ``(M,)`` (ids into ``primitive_names``) for one ``dt_s``."""
        if self._fused:
            return self._step_fused(primitive)
        rpm = self.command_rpm(primitive)
        self._rpm[:] = rpm
        af = self.airframe
        np.clip((rpm - af.hover_rpm) / (af.max_rpm - af.hover_rpm), -1.0, 1.0, out=self._a_mot)
        if self._fast_dyn:
            self.backend.step_unchecked(self._rpm)
        else:
            self.backend.step(self._rpm)
        self.step_count += 1
        return self.events()

    def _step_fused(self, primitive: Any) -> SimStep:
        ids = primitive
        if not (isinstance(ids, np.ndarray) and ids.dtype == np.int64 and ids.shape == (self.num_uavs,)):
            ids = self.primitives.check(primitive, self.num_uavs).astype(np.int64)
        b, sp, c = self.backend, self.airspace, self.controller
        n = _fused_step_jit(ids, self._velocity_mode, self.primitives.velocity_mps, self.primitives.a_mot,
                            self._hover_rpm, self._max_rpm, b.pos_m, b.quat_xyzw, b.vel_mps, b.rates_rps, self._rpm,
                            self._a_mot, c.integral, c._g, b.substeps, b.sub_dt_s, b._p, b.diverged, self._target,
                            sp.size_m, sp.d_safe_m, self._cos_flip, self.target_radius_m, sp.obstacle_min_m,
                            sp.obstacle_max_m, self._flags, self._dist, self._pairs, self._v_cmd)
        if n < 0:
            self.primitives.check(ids, self.num_uavs)  # raises the precise message
        self.step_count += 1
        if n > self._pairs.shape[0]:
            n = self._events_compiled()  # more pairs than the buffer holds: grow it, recount
        return self._simstep(n)

    def _events_compiled(self) -> int:
        """Events of the current state into ``_flags``, ``_dist``, ``_pairs`` (grown until every
        separation pair fits); returns the number of pairs."""
        b, sp = self.backend, self.airspace
        while True:
            n = events_kernel(b.pos_m, b.quat_xyzw, self._target, b.diverged, sp.size_m, sp.d_safe_m,
                              self._cos_flip, self.target_radius_m, sp.obstacle_min_m, sp.obstacle_max_m,
                              self._flags, self._dist, self._pairs)
            if n <= self._pairs.shape[0]:
                return n
            self._pairs = np.zeros((2 * n, 2), dtype=np.int64)

    def _simstep(self, n: int) -> SimStep:
        f = self._flags.copy()
        return SimStep(a_mot=self._a_mot.copy(), separation=f[:, 0], separation_pairs=self._pairs[:n].copy(),
                       ground=f[:, 1], out_of_bounds=f[:, 2], obstacle=f[:, 3], flipped=f[:, 4],
                       crashed=f[:, 5], dist_to_target_m=self._dist.copy(), reached=f[:, 6])

    def events(self) -> SimStep:
        """Events and distances of the current state (what :meth:`step` returns)."""
        b, sp = self.backend, self.airspace
        pos, q = b.pos_m, b.quat_xyzw
        if self._use_numba:
            return self._simstep(self._events_compiled())
        separation, pairs = sp.separation(pos)
        ground = sp.ground(pos)
        oob = sp.out_of_bounds(pos)
        obstacle = sp.in_obstacle(pos)
        cos_tilt = 1.0 - 2.0 * (q[:, 0] ** 2 + q[:, 1] ** 2)  # world z of body z
        flipped = (cos_tilt < self._cos_flip) | b.diverged
        crashed = separation | ground | oob | obstacle | flipped
        dist = np.linalg.norm(pos - self._target, axis=1)
        return SimStep(a_mot=self._a_mot.copy(), separation=separation, separation_pairs=pairs, ground=ground,
                       out_of_bounds=oob, obstacle=obstacle, flipped=flipped, crashed=crashed,
                       dist_to_target_m=dist, reached=dist <= self.target_radius_m)

    def close(self) -> None:
        """Release the physics backend."""
        self.backend.close()
