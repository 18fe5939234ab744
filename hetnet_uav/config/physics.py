"""Physics backend and airframe (owned by the sim layer)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import List

from .fields import bounded


@dataclass
class ControllerConfig:
    """Batched cascaded PID (velocity -> attitude -> RPM) and the motion primitives."""

    mode: str = bounded(choices=["velocity", "rpm_pattern"])  # rpm_pattern: paper-literal a_mot
    cruise_speed_mps: float = bounded(gt=0.0, le=30.0)  # horizontal primitive speed
    climb_speed_mps: float = bounded(gt=0.0, le=10.0)  # vertical primitive speed
    primitives: List[str] = field(default_factory=list)  # names, see sim.primitives
    rpm_pattern_delta: float = bounded(gt=0.0, le=1.0)  # |a_mot| of one rpm_pattern primitive
    max_tilt_rad: float = bounded(gt=0.0, le=1.2)
    vel_kp: List[float] = bounded(ge=0.0, length=3)
    vel_ki: List[float] = bounded(ge=0.0, length=3)
    att_kp: List[float] = bounded(ge=0.0, length=3)
    att_kd: List[float] = bounded(ge=0.0, length=3)


@dataclass
class PhysicsConfig:
    """Which physics backend integrates the swarm, and at what rates."""

    backend: str = bounded(choices=["dyn", "pybullet", "gpd"])
    urdf: str = "hetnet_quad.urdf"  # file name under hetnet_uav/assets, or a path
    dt_s: float = bounded(gt=0.0, le=1.0)  # T_fast, control period
    substeps: int = bounded(ge=1, le=1000)  # physics substeps per control period
    gravity_mps2: float = bounded(gt=0.0)  # g
    mass_kg: float = bounded(gt=0.0)  # M_u; must equal the URDF's mass
    ground_effect: bool = True
    drag: bool = True
    use_numba: bool = True
    flip_tilt_rad: float = bounded(1.5707963267948966, gt=0.0, le=3.1416)  # tilt beyond this = flipped (crash)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
