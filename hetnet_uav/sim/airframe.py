"""The quadrotor airframe, parsed from a URDF in gym-pybullet-drones' format.

One source of truth for every physics backend: ``hetnet_uav/assets/hetnet_quad.urdf``.
Derived constants follow gym-pybullet-drones' definitions (``BaseAviary``):
``hover_rpm = sqrt(m g / (4 kf))``, ``max_rpm = sqrt(thrust2weight m g / (4 kf))``.
RPM means revolutions per minute throughout.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

ASSETS_DIR = Path(__file__).resolve().parent.parent / "assets"

#: Yaw reaction-torque sign of rotors 0..3 (gym-pybullet-drones CF2X convention:
#: ``tau_z = km * (-w0^2 + w1^2 - w2^2 + w3^2)``).
YAW_TORQUE_SIGN = np.array([-1.0, 1.0, -1.0, 1.0])


def resolve_urdf(urdf: str) -> Path:
    """A URDF file name under ``hetnet_uav/assets`` or a path to one."""
    p = Path(urdf).expanduser()
    if p.is_file():
        return p.resolve()
    q = ASSETS_DIR / urdf
    if q.is_file():
        return q
    raise FileNotFoundError(f"physics.urdf={urdf!r}: no such file (looked in {ASSETS_DIR} and the path itself)")


@dataclass(frozen=True)
class Airframe:
    """Physical constants of one quadrotor (all UAVs of a swarm share one airframe).

    :param mass_kg: total mass M_u (kg)
    :param arm_m: centre-to-rotor distance (m); X configuration, rotor i at
        ``(+-arm/sqrt2, +-arm/sqrt2, 0)`` in the body frame (x forward, y left, z up)
    :param ixx, iyy, izz: principal moments of inertia (kg m^2)
    :param kf: thrust coefficient, rotor thrust = kf * rpm^2 (N / rpm^2)
    :param km: yaw-torque coefficient, rotor torque = km * rpm^2 (N m / rpm^2)
    :param thrust2weight: maximum total thrust over weight (-)
    :param prop_radius_m: propeller radius (m)
    :param drag_coeff_xy, drag_coeff_z: rotor-drag coefficients (N per m/s per rad/s
        of summed rotor speed), body axes
    :param gnd_eff_coeff: ground-effect coefficient (-)
    :param gravity_mps2: g used for hover_rpm / max_rpm (m/s^2)
    """

    mass_kg: float
    arm_m: float
    ixx: float
    iyy: float
    izz: float
    kf: float
    km: float
    thrust2weight: float
    prop_radius_m: float
    drag_coeff_xy: float
    drag_coeff_z: float
    gnd_eff_coeff: float
    max_speed_kmh: float = 0.0
    dw_coeff_1: float = 0.0
    dw_coeff_2: float = 0.0
    dw_coeff_3: float = 0.0
    collision_radius_m: float = 0.0
    collision_height_m: float = 0.0
    gravity_mps2: float = 9.81
    urdf_path: str = ""

    # ---- derived constants (gym-pybullet-drones definitions) -------------------------
    @property
    def weight_n(self) -> float:
        """m g (N)."""
        return self.mass_kg * self.gravity_mps2

    @property
    def hover_rpm(self) -> float:
        """Rotor speed at which 4 kf rpm^2 = m g (rpm)."""
        return math.sqrt(self.weight_n / (4.0 * self.kf))

    @property
    def max_rpm(self) -> float:
        """Rotor speed of maximum thrust, 4 kf rpm^2 = thrust2weight m g (rpm)."""
        return math.sqrt(self.thrust2weight * self.weight_n / (4.0 * self.kf))

    @property
    def max_thrust_n(self) -> float:
        """Total thrust of four rotors at max_rpm (N)."""
        return 4.0 * self.kf * self.max_rpm**2

    @property
    def inertia_kgm2(self) -> np.ndarray:
        """Diagonal of the inertia tensor, (3,) (kg m^2)."""
        return np.array([self.ixx, self.iyy, self.izz])

    @property
    def drag_coeff(self) -> np.ndarray:
        """Body-axis rotor-drag coefficients (3,) (N per m/s per rad/s)."""
        return np.array([self.drag_coeff_xy, self.drag_coeff_xy, self.drag_coeff_z])

    @property
    def rotor_positions_m(self) -> np.ndarray:
        """Rotor hub positions in the body frame, (4,3) (m), X configuration."""
        a = self.arm_m / math.sqrt(2.0)
        return np.array([[a, a, 0.0], [-a, a, 0.0], [-a, -a, 0.0], [a, -a, 0.0]])

    @property
    def yaw_torque_sign(self) -> np.ndarray:
        """Sign of each rotor's reaction torque about body z, (4,)."""
        return YAW_TORQUE_SIGN.copy()

    @property
    def gnd_eff_h_clip_m(self) -> float:
        """Lowest prop height used by the ground-effect model (m).

        Same bound as gym-pybullet-drones: it caps the extra thrust at 4/15 of the
        rotor's own thrust, ``(R / 4 h_clip)^2 * coeff = 4/15``.
        """
        return 0.25 * self.prop_radius_m * math.sqrt(15.0 * self.gnd_eff_coeff / 4.0)

    def rpm_to_a_mot(self, rpm: np.ndarray) -> np.ndarray:
        """Normalized rotor command: ``a = (rpm - hover) / (max - hover)``, clipped to [-1, 1].

        -1 is ``2 hover - max`` rpm (the symmetric lower bound around hover), 0 is hover,
        +1 is max_rpm.
        """
        h, mx = self.hover_rpm, self.max_rpm
        return np.clip((np.asarray(rpm, dtype=float) - h) / (mx - h), -1.0, 1.0)

    def a_mot_to_rpm(self, a_mot: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`rpm_to_a_mot`, clipped to [0, max_rpm] (rpm)."""
        h, mx = self.hover_rpm, self.max_rpm
        a = np.clip(np.asarray(a_mot, dtype=float), -1.0, 1.0)
        return np.clip(h + a * (mx - h), 0.0, mx)

    # ---- construction ----------------------------------------------------------------
    @classmethod
    def from_urdf(cls, path: str | Path, gravity_mps2: float = 9.81) -> Airframe:
        """Parse a gym-pybullet-drones-format URDF (``<properties>`` plus base_link)."""
        path = resolve_urdf(str(path))
        root = ET.parse(path).getroot()
        props = root.find("properties")
        if props is None:
            raise ValueError(f"{path}: no <properties> tag (gym-pybullet-drones format expected)")
        base = next((ln for ln in root.findall("link") if ln.get("name") == "base_link"), None)
        if base is None:
            raise ValueError(f"{path}: no base_link")
        inertial = base.find("inertial")
        mass = float(inertial.find("mass").get("value"))
        inertia = inertial.find("inertia")
        cyl = base.find("collision/geometry/cylinder")

        def p(name: str, default: Any = None) -> float:
            v = props.get(name)
            if v is None:
                if default is None:
                    raise ValueError(f"{path}: <properties> lacks attribute {name!r}")
                return default
            return float(v)

        return cls(
            mass_kg=mass,
            arm_m=p("arm"),
            ixx=float(inertia.get("ixx")),
            iyy=float(inertia.get("iyy")),
            izz=float(inertia.get("izz")),
            kf=p("kf"),
            km=p("km"),
            thrust2weight=p("thrust2weight"),
            prop_radius_m=p("prop_radius"),
            drag_coeff_xy=p("drag_coeff_xy"),
            drag_coeff_z=p("drag_coeff_z"),
            gnd_eff_coeff=p("gnd_eff_coeff"),
            max_speed_kmh=p("max_speed_kmh", 0.0),
            dw_coeff_1=p("dw_coeff_1", 0.0),
            dw_coeff_2=p("dw_coeff_2", 0.0),
            dw_coeff_3=p("dw_coeff_3", 0.0),
            collision_radius_m=float(cyl.get("radius")) if cyl is not None else 0.0,
            collision_height_m=float(cyl.get("length")) if cyl is not None else 0.0,
            gravity_mps2=float(gravity_mps2),
            urdf_path=str(path),
        )

    @classmethod
    def from_config(cls, physics_cfg: Any) -> Airframe:
        """The airframe of ``physics.urdf``; checks ``physics.mass_kg`` against the URDF.

        Raises :class:`hetnet_uav.config.ConfigError` (one line) on a mass mismatch.
        """
        from hetnet_uav.config.validate import ConfigError

        af = cls.from_urdf(physics_cfg.urdf, gravity_mps2=float(physics_cfg.gravity_mps2))
        if not math.isclose(float(physics_cfg.mass_kg), af.mass_kg, rel_tol=1e-9, abs_tol=1e-12):
            raise ConfigError(
                "physics.mass_kg", float(physics_cfg.mass_kg),
                f"= {af.mass_kg} kg, the mass of the URDF {Path(af.urdf_path).name} (edit both together)",
            )
        return af
