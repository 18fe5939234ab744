"""Physics backends behind one interface (:class:`~.base.PhysicsBackend`), chosen by
``physics.backend``: ``dyn`` (default, numba rigid-body), ``pybullet``, ``gpd``."""

from __future__ import annotations

from typing import Any

from .base import PhysicsBackend

BACKENDS = ("dyn", "pybullet", "gpd")


class BackendUnavailable(RuntimeError):
    """A backend whose module or optional dependency cannot be imported (one-line message)."""


def make_backend(physics_cfg: Any, airframe: Any, num_uavs: int) -> PhysicsBackend:
    """Build the backend named by ``physics_cfg.backend`` for ``num_uavs`` UAVs.

    The pybullet and gpd modules are imported only when chosen, so a missing module or
    package fails here with one line saying what is missing.
    """
    name = str(physics_cfg.backend)
    if name == "dyn":
        from .dyn import DynBackend as cls
    elif name == "pybullet":
        try:
            from .pybullet_backend import PyBulletBackend as cls
        except ImportError as exc:
            raise BackendUnavailable(f"physics.backend=pybullet is unavailable: {exc}") from None
    elif name == "gpd":
        try:
            from .gpd import GPDBackend as cls
        except ImportError as exc:
            raise BackendUnavailable(
                f"physics.backend=gpd is unavailable ({exc}); install gym-pybullet-drones: "
                'pip install "gym-pybullet-drones @ git+https://github.com/utiasDSL/gym-pybullet-drones.git"'
            ) from None
    else:
        raise ValueError(f"physics.backend={name!r}: allowed: {', '.join(BACKENDS)}")
    return cls(physics_cfg, airframe, num_uavs)


__all__ = ["BACKENDS", "BackendUnavailable", "PhysicsBackend", "make_backend"]
