"""Discrete motion primitives (``physics.controller.primitives``).

A name is ``hover`` or a concatenation of signed axes: ``+x``, ``-z``, ``+x+y``, ``-x+z``…
(world axes: x east, y north, z up).

- ``controller.mode=velocity``: a primitive is a world velocity set-point (m/s) for the
  cascaded PID. Horizontal axes move at ``cruise_speed_mps`` (a diagonal is scaled so
  that its horizontal speed is the cruise speed), ``z`` at ``climb_speed_mps``.
- ``controller.mode=rpm_pattern`` (paper-literal): a primitive is a fixed normalized
  rotor command ``a_mot in [-1,1]^4`` (the paper's action, a perturbation around hover),
  ``delta = rpm_pattern_delta``: ``+z`` all rotors ``+delta``; ``+x`` pitches nose down
  (rear rotors 1, 2 up, front 0, 3 down); ``+y`` rolls toward +y (rotors 2, 3 up, 0, 1
  down); the patterns of a combined name add, clipped to [-1, 1]. Every pattern has zero
  net yaw torque to first order. Held open-loop, a tilting pattern keeps rotating the UAV.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any

import numpy as np

_TOKEN = re.compile(r"([+-])([xyz])")
_AXIS = {"x": 0, "y": 1, "z": 2}
#: a_mot pattern of each +axis (rotors 0..3 at body (+,+), (-,+), (-,-), (+,-))
_PATTERN = {
    "x": np.array([-1.0, 1.0, 1.0, -1.0]),
    "y": np.array([-1.0, -1.0, 1.0, 1.0]),
    "z": np.array([1.0, 1.0, 1.0, 1.0]),
}


def parse_primitive(name: str) -> np.ndarray:
    """Signed axis vector ``(3,)`` of a primitive name, e.g. ``"+x-z" -> [1, 0, -1]``."""
    if name == "hover":
        return np.zeros(3)
    tokens = _TOKEN.findall(name)
    if not tokens or "".join(s + a for s, a in tokens) != name:
        raise ValueError(f"physics.controller.primitives: unknown primitive {name!r}; "
                         "use 'hover' or signed axes such as '+x', '-z', '+x+y'")
    vec = np.zeros(3)
    for sign, axis in tokens:
        if vec[_AXIS[axis]] != 0:
            raise ValueError(f"physics.controller.primitives: axis {axis!r} repeated in {name!r}")
        vec[_AXIS[axis]] = 1.0 if sign == "+" else -1.0
    return vec


class PrimitiveTable:
    """Lookup tables of the configured primitives.

    :param ctrl_cfg: ``physics.controller``
    :ivar names: primitive names, index = action id
    :ivar velocity_mps: ``(P,3)`` velocity set-points (velocity mode)
    :ivar a_mot: ``(P,4)`` rotor patterns (rpm_pattern mode)
    """

    def __init__(self, ctrl_cfg: Any):
        names: Sequence[str] = list(ctrl_cfg.primitives)
        if not names:
            raise ValueError("physics.controller.primitives: at least one primitive is required")
        if len(set(names)) != len(names):
            raise ValueError(f"physics.controller.primitives: duplicate names in {list(names)}")
        self.names = [str(n) for n in names]
        self.mode = str(ctrl_cfg.mode)
        axes = np.array([parse_primitive(n) for n in self.names])
        vel = axes.copy()
        hxy = np.hypot(vel[:, 0], vel[:, 1])
        vel[:, :2] *= float(ctrl_cfg.cruise_speed_mps) / np.where(hxy > 0, hxy, 1.0)[:, None]
        vel[:, 2] *= float(ctrl_cfg.climb_speed_mps)
        self.velocity_mps = vel
        pat = sum(axes[:, [k]] * _PATTERN[a][None, :] for a, k in _AXIS.items())
        self.a_mot = np.clip(float(ctrl_cfg.rpm_pattern_delta) * pat, -1.0, 1.0)

    def __len__(self) -> int:
        return len(self.names)

    def check(self, primitive: Any, num_uavs: int) -> np.ndarray:
        """Validate an action vector ``(M,)`` of primitive ids; returns int64."""
        a = primitive if isinstance(primitive, np.ndarray) else np.asarray(primitive)
        if a.shape != (num_uavs,):
            raise ValueError(f"primitive: expected shape ({num_uavs},), got {a.shape}")
        if a.dtype.kind not in "iu":
            if a.dtype.kind == "f" and np.all(np.isfinite(a)) and np.all(a == np.round(a)):
                a = a.astype(np.int64)
            else:
                raise ValueError(f"primitive: integer ids expected, got dtype {a.dtype}")
        if a.size and not (0 <= a.min() and a.max() < len(self.names)):
            raise ValueError(f"primitive: ids must lie in [0, {len(self.names) - 1}], got {a.min()}..{a.max()}")
        return a
