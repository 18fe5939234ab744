"""The airframe URDF and the ``dyn`` backend against hand-derived physics."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from hetnet_uav.config import compose
from hetnet_uav.sim.airframe import ASSETS_DIR, Airframe
from hetnet_uav.sim.backends import make_backend

G = 9.81
LEVEL = [0.0, 0.0, 0.0, 1.0]


def _urdf_numbers():
    """The URDF's raw numbers, read here independently of Airframe."""
    root = ET.parse(ASSETS_DIR / "hetnet_quad.urdf").getroot()
    props = {k: float(v) for k, v in root.find("properties").attrib.items()}
    base = root.find("link")
    props["mass"] = float(base.find("inertial/mass").get("value"))
    props.update({k: float(v) for k, v in base.find("inertial/inertia").attrib.items()})
    return props


def _backend(m=1, **over):
    ov = [f"physics.{k}={v}" for k, v in over.items()]
    cfg = compose(ov)
    af = Airframe.from_config(cfg.physics)
    return make_backend(cfg.physics, af, m), af, cfg


@pytest.fixture(params=[True, False], ids=["numba", "numpy"])
def use_numba(request):
    return request.param


def test_urdf_is_gym_pybullet_drones_format_and_matches_the_config():
    u = _urdf_numbers()
    root = ET.parse(ASSETS_DIR / "hetnet_quad.urdf").getroot()
    assert root[0].tag == "properties"  # gym-pybullet-drones reads URDF_TREE[0]
    assert root[1][2][1][0].tag == "cylinder"  # ... and the collision cylinder at [1][2][1][0]
    for key in ("arm", "kf", "km", "thrust2weight", "max_speed_kmh", "gnd_eff_coeff", "prop_radius",
                "drag_coeff_xy", "drag_coeff_z", "dw_coeff_1", "dw_coeff_2", "dw_coeff_3"):
        assert key in u, key
    assert [ln.get("name") for ln in root.findall("link")][1:5] == [f"prop{i}_link" for i in range(4)]
    cfg = compose([])
    assert u["mass"] == cfg.physics.mass_kg == 1.5  # Table I M_u
    af = Airframe.from_config(cfg.physics)
    # hover: m g = 4 kf rpm^2; max: thrust2weight m g = 4 kf rpm_max^2
    assert af.hover_rpm == pytest.approx(math.sqrt(1.5 * G / (4 * u["kf"])), rel=1e-12)
    assert af.max_rpm == pytest.approx(math.sqrt(u["thrust2weight"] * 1.5 * G / (4 * u["kf"])), rel=1e-12)
    assert 2.0 <= u["thrust2weight"] <= 2.5
    # rotors at (+-arm/sqrt2, +-arm/sqrt2)
    np.testing.assert_allclose(np.abs(af.rotor_positions_m[:, :2]), u["arm"] / math.sqrt(2))


def test_hover_rpm_holds_altitude_for_10_s(use_numba):
    b, _, _ = _backend(use_numba=use_numba)
    u = _urdf_numbers()
    hover = math.sqrt(u["mass"] * G / (4 * u["kf"]))  # m g = 4 kf rpm^2
    b.set_state([0], [[500.0, 500.0, 100.0]], [LEVEL], [[0, 0, 0]], [[0, 0, 0]])
    z = []
    for _ in range(200):  # 200 x 0.05 s = 10 s
        b.step(np.full((1, 4), hover))
        z.append(b.pos_m[0, 2])
    assert np.max(np.abs(np.array(z) - 100.0)) < 0.1
    np.testing.assert_allclose(b.pos_m[0, :2], [500.0, 500.0], atol=1e-9)


@pytest.mark.parametrize("drag", [True, False])
def test_free_fall_with_rotors_off_is_z0_minus_g_t2_over_2(use_numba, drag):
    b, _, _ = _backend(use_numba=use_numba, drag=drag)
    z0, vx0 = 250.0, 3.0
    b.set_state([0], [[100.0, 100.0, z0]], [LEVEL], [[vx0, 0, 0]], [[0, 0, 0]])
    for k in range(1, 41):  # 2 s
        b.step(np.zeros((1, 4)))
        t = 0.05 * k
        # rotor drag is proportional to rotor speed, so with rotors off it vanishes
        assert b.pos_m[0, 2] == pytest.approx(z0 - G * t**2 / 2, abs=1e-9)
        assert b.vel_mps[0, 2] == pytest.approx(-G * t, abs=1e-9)
        assert b.pos_m[0, 0] == pytest.approx(100.0 + vx0 * t, abs=1e-9)


def test_rotor_torques_follow_the_x_configuration(use_numba):
    b, _, _ = _backend(m=2, use_numba=use_numba, ground_effect=False, drag=False)
    u = _urdf_numbers()
    h = math.sqrt(u["mass"] * G / (4 * u["kf"]))
    d = 0.01 * h
    # UAV 0: rear rotors 1, 2 faster -> pitch torque tau_y = l (-f0 + f1 + f2 - f3) > 0
    # UAV 1: rotors 1, 3 faster -> yaw torque tau_z = km (-w0^2 + w1^2 - w2^2 + w3^2) > 0
    rpm = np.array([[h - d, h + d, h + d, h - d], [h - d, h + d, h - d, h + d]])
    l = u["arm"] / math.sqrt(2)
    f = u["kf"] * rpm**2
    tau_y = l * (-f[0, 0] + f[0, 1] + f[0, 2] - f[0, 3])
    tau_z = u["km"] * (-rpm[1, 0] ** 2 + rpm[1, 1] ** 2 - rpm[1, 2] ** 2 + rpm[1, 3] ** 2)
    b.set_state([0, 1], [[100, 100, 100]] * 2, [LEVEL] * 2, [[0, 0, 0]] * 2, [[0, 0, 0]] * 2)
    b.step(rpm)
    dt = 0.05
    # single-axis rotation from rest: no gyroscopic term, w = tau / I * dt
    assert b.rates_rps[0, 1] == pytest.approx(tau_y / u["iyy"] * dt, rel=1e-9)
    assert b.rates_rps[1, 2] == pytest.approx(tau_z / u["izz"] * dt, rel=1e-9)
    assert abs(b.rates_rps[0, 0]) < 1e-12 and abs(b.rates_rps[1, 0]) < 1e-12
    # nose down (positive pitch about body y) tilts thrust toward +x
    for _ in range(5):
        b.step(rpm)
    assert b.vel_mps[0, 0] > 0


def test_rotor_drag_decays_speed_exponentially(use_numba):
    b, _, _ = _backend(use_numba=use_numba, ground_effect=False)
    u = _urdf_numbers()
    h = math.sqrt(u["mass"] * G / (4 * u["kf"]))
    # level flight at hover rpm: drag = -c_xy * sum(2 pi rpm / 60) * v  ->  v(t) = v0 exp(-k t)
    k = u["drag_coeff_xy"] * 4 * h * 2 * math.pi / 60 / u["mass"]
    b.set_state([0], [[100, 100, 100]], [LEVEL], [[10.0, 0, 0]], [[0, 0, 0]])
    for _ in range(20):
        b.step(np.full((1, 4), h))
    assert b.vel_mps[0, 0] == pytest.approx(10.0 * math.exp(-k * 1.0), rel=1e-3)
    assert 0.1 < k < 0.5  # rotor drag of a 1.5 kg quadrotor: ~0.2-0.4 1/s


def test_ground_effect_adds_thrust_near_the_ground(use_numba):
    b, _, _ = _backend(use_numba=use_numba, drag=False)
    u = _urdf_numbers()
    h = math.sqrt(u["mass"] * G / (4 * u["kf"]))
    z0 = 0.3
    # per rotor: extra = kf rpm^2 * C (R / 4 z)^2 -> a = g C (R / 4 z)^2 at hover rpm
    a = G * u["gnd_eff_coeff"] * (u["prop_radius"] / (4 * z0)) ** 2
    b.set_state([0], [[100, 100, z0]], [LEVEL], [[0, 0, 0]], [[0, 0, 0]])
    b.step(np.full((1, 4), h))
    assert b.vel_mps[0, 2] == pytest.approx(a * 0.05, rel=0.02)
    b2, _, _ = _backend(use_numba=use_numba, drag=False, ground_effect=False)
    b2.set_state([0], [[100, 100, z0]], [LEVEL], [[0, 0, 0]], [[0, 0, 0]])
    b2.step(np.full((1, 4), h))
    assert abs(b2.vel_mps[0, 2]) < 1e-12


def test_numba_and_numpy_kernels_agree_on_a_tumbling_swarm():
    rng = np.random.default_rng(7)
    m = 6
    q = rng.normal(size=(m, 4))
    pos = rng.uniform([0, 0, 0.2], [100, 100, 5], size=(m, 3))
    vel, rates = rng.normal(size=(m, 3)) * 3, rng.normal(size=(m, 3))
    frac = rng.uniform(0.5, 1.0, size=(m, 4))
    out = []
    for nb in (True, False):
        b, af, _ = _backend(m=m, use_numba=nb)
        b.set_state(np.arange(m), pos, q, vel, rates)
        for _ in range(10):
            b.step(frac * af.max_rpm)
        out.append(np.concatenate([b.pos_m, b.quat_xyzw, b.vel_mps, b.rates_rps], axis=1))
    np.testing.assert_allclose(out[0], out[1], rtol=1e-9, atol=1e-9)


def test_diverging_state_is_reset_finite_and_flagged(use_numba):
    b, af, _ = _backend(m=3, use_numba=use_numba)
    b.set_state([0, 1, 2], [[10, 10, 50], [20, 20, 50], [30, 30, 50]], [LEVEL] * 3,
                [[0, 0, 0], [150.0, 0, 0], [0, 0, 0]], [[0, 0, 0]] * 3)
    b.vel_mps[2] = np.nan  # a numerical blow-up inside the state
    b.step(np.full((3, 4), af.hover_rpm))
    assert b.diverged.tolist() == [False, True, True]
    for arr in (b.pos_m, b.quat_xyzw, b.vel_mps, b.rates_rps):
        assert np.isfinite(arr).all()
    np.testing.assert_allclose(b.pos_m[1], [20, 20, 50])  # pre-step position kept
    np.testing.assert_allclose(b.vel_mps[1:], 0.0)
    with pytest.raises(ValueError, match="vel_mps"):
        b.set_state([0], [[0, 0, 1]], [LEVEL], [[np.nan, 0, 0]], [[0, 0, 0]])
    with pytest.raises(ValueError, match="rpm"):
        b.step(np.full((3, 4), np.nan))


def test_rpm_is_clipped_to_the_motor_range():
    b, af, _ = _backend()
    b.set_state([0], [[100, 100, 100]], [LEVEL], [[0, 0, 0]], [[0, 0, 0]])
    b.step(np.array([[-5.0, 1e9, af.hover_rpm, af.hover_rpm]]))
    assert b.rpm.min() == 0.0 and b.rpm.max() == pytest.approx(af.max_rpm)
