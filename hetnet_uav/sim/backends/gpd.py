"""``gpd``: an adapter onto gym-pybullet-drones' ``CtrlAviary``, flying our URDF.

An optional extra (gym-pybullet-drones is not on PyPI); install it with::

    pip install "gym-pybullet-drones @ git+https://github.com/utiasDSL/gym-pybullet-drones.git"

The forces are gym-pybullet-drones' own (``BaseAviary._physics`` per-rotor forces on the
prop links and the yaw torque on the centre-of-mass link, plus ``_groundEffect`` /
``_drag`` / ``_downwash`` by its ``Physics`` mode), integrated by pybullet at
``ctrl_freq * substeps`` Hz. Our flags choose the mode:

===================================  ===========================
``physics.ground_effect, drag``      gym-pybullet-drones mode
===================================  ===========================
false, false                         ``Physics.PYB``
true, false                          ``Physics.PYB_GND``
false, true                          ``Physics.PYB_DRAG``
true, true                           ``Physics.PYB_GND_DRAG_DW`` (adds its downwash model)
===================================  ===========================

Its drag differs from ours (world axes, previous control step's rpm), so only
``drag=false`` is comparable with ``dyn`` to rounding. ``Physics.DYN`` is not used: its
hard-coded CF2X mixer assumes cf2x's rotor numbering, not our URDF's.

What the adapter changes in the aviary so that it simulates the same problem as ``dyn``:
gravity ``physics.gravity_mps2`` (BaseAviary hard-codes 9.8), the URDF path (BaseAviary
only looks in its own ``assets/``), no ground plane (the swarm reports ground events),
no collisions between UAVs, pybullet's default damping (0.04) removed, its 100 m/s and
100 rad/s velocity clamp lifted and sleeping disabled. gym-pybullet-drones 2.1 imports
``pkg_resources``, which setuptools >= 81 no longer ships; when it is missing, a
minimal stand-in (``resource_filename`` only) is visible during that import alone.
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import math
import os
import sys
import types
import warnings
from typing import Any

import numpy as np

from ..airframe import Airframe, resolve_urdf
from .base import PhysicsBackend, check_rpm, divergence_mask
from .pybullet_backend import rotmat

INSTALL_HINT = 'pip install "gym-pybullet-drones @ git+https://github.com/utiasDSL/gym-pybullet-drones.git"'
_MAX_COORDINATE_VELOCITY = 1.0e5


def _unavailable(reason: str) -> Exception:
    from . import BackendUnavailable  # late: this module is imported by the package lazily

    return BackendUnavailable(f"physics.backend=gpd needs gym-pybullet-drones ({reason}); install it: {INSTALL_HINT}")


def _pkg_resources_standin() -> types.ModuleType:
    """The one ``pkg_resources`` function gym-pybullet-drones uses."""
    mod = types.ModuleType("pkg_resources")

    def resource_filename(package: str, resource: str) -> str:
        spec = importlib.util.find_spec(package)
        if spec is None or not spec.submodule_search_locations:
            raise ImportError(f"no package {package!r}")
        return os.path.join(next(iter(spec.submodule_search_locations)), *resource.split("/"))

    mod.resource_filename = resource_filename  # type: ignore[attr-defined]
    return mod


def import_gpd() -> tuple[type, Any]:
    """``(CtrlAviary, Physics)`` from gym-pybullet-drones, or a one-line BackendUnavailable."""
    try:
        import gym_pybullet_drones  # noqa: F401
    except ImportError as exc:
        raise _unavailable(str(exc)) from None
    standin = None
    if "pkg_resources" not in sys.modules:
        try:
            import pkg_resources  # noqa: F401
        except ImportError:
            standin = sys.modules["pkg_resources"] = _pkg_resources_standin()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            from gym_pybullet_drones.envs.CtrlAviary import CtrlAviary
            from gym_pybullet_drones.utils.enums import Physics
    except ImportError as exc:
        raise _unavailable(f"installed but not importable: {exc}") from None
    finally:
        if standin is not None and sys.modules.get("pkg_resources") is standin:
            del sys.modules["pkg_resources"]
    return CtrlAviary, Physics


def _aviary_class(ctrl_aviary: type) -> type:
    """A CtrlAviary that flies a URDF from anywhere under a gravity of our choosing."""

    class HetnetAviary(ctrl_aviary):  # type: ignore[misc, valid-type]
        def __init__(self, urdf_path: str, gravity_mps2: float, **kwargs: Any):
            self._hetnet_urdf = urdf_path
            self._hetnet_gravity = gravity_mps2
            super().__init__(**kwargs)

        def _parseURDFParameters(self):
            # runs after BaseAviary set G = 9.8 and URDF = '<model>.urdf', before either is used
            import gym_pybullet_drones

            assets = os.path.join(os.path.dirname(gym_pybullet_drones.__file__), "assets")
            self.G = self._hetnet_gravity
            self.URDF = os.path.relpath(self._hetnet_urdf, assets).replace(os.sep, "/")
            return super()._parseURDFParameters()

        def _housekeeping(self):
            super()._housekeeping()
            import pybullet as p

            cid = self.CLIENT
            p.removeBody(self.PLANE_ID, physicsClientId=cid)
            for b in self.DRONE_IDS:
                p.changeDynamics(int(b), -1, linearDamping=0.0, angularDamping=0.0,
                                 maxJointVelocity=_MAX_COORDINATE_VELOCITY,
                                 activationState=p.ACTIVATION_STATE_DISABLE_SLEEPING, physicsClientId=cid)
                for link in range(-1, p.getNumJoints(int(b), physicsClientId=cid)):
                    p.setCollisionFilterGroupMask(int(b), link, 0, 0, physicsClientId=cid)

    return HetnetAviary


class GPDBackend(PhysicsBackend):
    """gym-pybullet-drones' aviary behind the :class:`~.base.PhysicsBackend` interface.

    :param physics_cfg: the ``physics`` config node; ``1 / dt_s`` must be a whole number of Hz
    :param airframe: the :class:`~hetnet_uav.sim.airframe.Airframe` of the URDF it flies
    :param num_uavs: M
    :raises BackendUnavailable: gym-pybullet-drones is not installed (one line, with the
        pip command)
    """

    name = "gpd"

    def __init__(self, physics_cfg: Any, airframe: Airframe, num_uavs: int):
        ctrl_aviary, physics = import_gpd()
        super().__init__(physics_cfg, airframe, num_uavs)
        ctrl_hz = 1.0 / self.dt_s
        if abs(ctrl_hz - round(ctrl_hz)) > 1e-9 * ctrl_hz:
            raise ValueError(f"physics.dt_s={self.dt_s}: the gpd backend needs 1/dt_s to be a whole number of Hz")
        mode = {(False, False): "PYB", (True, False): "PYB_GND", (False, True): "PYB_DRAG",
                (True, True): "PYB_GND_DRAG_DW"}[(self.ground_effect, self.drag)]
        self.gpd_physics = getattr(physics, mode)
        urdf = str(resolve_urdf(airframe.urdf_path or str(physics_cfg.urdf)))
        m = self.num_uavs
        grid = np.c_[np.arange(m) * 10.0, np.zeros(m), np.full(m, 10.0)]  # replaced by set_state
        self._env = None
        with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # pkg_resources' '..' deprecation, gymnasium's checks
            self._env = _aviary_class(ctrl_aviary)(
                urdf, self.gravity_mps2, num_drones=m, initial_xyzs=grid, initial_rpys=np.zeros((m, 3)),
                physics=self.gpd_physics, pyb_freq=round(ctrl_hz) * self.substeps,
                ctrl_freq=round(ctrl_hz), gui=False, record=False, obstacles=False, user_debug_gui=False)
        env = self._env
        if not (math.isclose(env.M, airframe.mass_kg) and math.isclose(env.KF, airframe.kf)
                and math.isclose(env.MAX_RPM, airframe.max_rpm, rel_tol=1e-9)):
            raise ValueError(f"physics.urdf: gym-pybullet-drones parsed m={env.M}, kf={env.KF}, "
                             f"max_rpm={env.MAX_RPM}; the airframe says {airframe.mass_kg}, {airframe.kf}, "
                             f"{airframe.max_rpm}")
        self._max_rpm = airframe.max_rpm
        self._write(np.arange(m))

    # ---- state transfer ----------------------------------------------------------------
    def _write(self, idx: np.ndarray) -> None:
        import pybullet as p

        env = self._env
        omega_world = np.einsum("kij,kj->ki", rotmat(self.quat_xyzw[idx]), self.rates_rps[idx])
        for i, pos, q, v, w in zip(idx.tolist(), self.pos_m[idx].tolist(), self.quat_xyzw[idx].tolist(),
                                   self.vel_mps[idx].tolist(), omega_world.tolist()):
            p.resetBasePositionAndOrientation(int(env.DRONE_IDS[i]), pos, q, physicsClientId=env.CLIENT)
            p.resetBaseVelocity(int(env.DRONE_IDS[i]), v, w, physicsClientId=env.CLIENT)
        env._updateAndStoreKinematicInformation()

    def _read(self) -> None:
        env = self._env
        self.pos_m[:], self.quat_xyzw[:], self.vel_mps[:] = env.pos, env.quat, env.vel
        self.rates_rps[:] = np.einsum("kji,kj->ki", rotmat(self.quat_xyzw), env.ang_v)

    # ---- interface -----------------------------------------------------------------------

    def step(self, rpm: np.ndarray) -> None:
        if self._env is None:
            raise RuntimeError("GPDBackend: step() after close()")
        rpm = check_rpm(rpm, self.num_uavs, self._max_rpm)
        self.rpm[:] = rpm
        x0 = self.pos_m.copy()
        self._env.step(rpm)
        self._read()
        bad = divergence_mask(self.pos_m, self.vel_mps, self.rates_rps, self.quat_xyzw)
        self.diverged[:] = bad
        if bad.any():  # same policy as dyn: pre-step position, level, at rest
            idx = np.flatnonzero(bad)
            self.pos_m[idx] = x0[idx]
            self.quat_xyzw[idx] = (0.0, 0.0, 0.0, 1.0)
            self.vel_mps[idx] = 0.0
            self.rates_rps[idx] = 0.0
            self._write(idx)

    @property
    def aviary(self) -> Any:
        """The underlying gym-pybullet-drones ``CtrlAviary`` (for inspection)."""
        return self._env

    def close(self) -> None:
        if getattr(self, "_env", None) is not None:
            env, self._env = self._env, None
            env.close()


__all__ = ["INSTALL_HINT", "GPDBackend", "import_gpd"]
