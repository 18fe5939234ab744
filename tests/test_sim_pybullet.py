"""The ``pybullet`` physics backend: hover, free fall, frames, set_state, divergence, and
agreement with ``dyn`` on the same command sequences.

Agreement tolerance (over 5 s, 100 control steps of 0.05 s, 10 substeps of h = 5 ms):
both backends apply the same forces, so velocities, body rates and attitudes agree to
1e-6 (m/s, rad/s, quaternion units); positions differ only by the integrators: ``dyn``
advances ``x += v h + a h^2 / 2`` (exact for constant acceleration), pybullet
semi-implicitly ``x += (v + a h) h``. Per substep the gap grows by ``a h^2 / 2``, so after
any number of substeps it is ``(h / 2) (v(t) - v(0))`` per axis: the tests allow exactly
that plus 1e-6 m (for the runs below at most ~0.05 m).
"""

import math

import numpy as np
import pytest

pytest.importorskip("pybullet")

from hetnet_uav.config import compose
from hetnet_uav.sim.airframe import Airframe
from hetnet_uav.sim.backends import make_backend
from hetnet_uav.sim.control import CascadedPID

LEVEL = np.array([0.0, 0.0, 0.0, 1.0])
STEPS_5S = 100  # 5 s at dt = 0.05 s


def build(backend, m, *overrides):
    cfg = compose([f"physics={backend}", *overrides])
    af = Airframe.from_config(cfg.physics)
    return make_backend(cfg.physics, af, m), af, cfg


def place(b, pos, quat=None, vel=None, rates=None):
    k = len(pos)
    b.set_state(np.arange(k), np.asarray(pos, float), np.tile(LEVEL, (k, 1)) if quat is None else quat,
                np.zeros((k, 3)) if vel is None else vel, np.zeros((k, 3)) if rates is None else rates)


def hover_rpm_by_hand(af, g):
    return math.sqrt(af.mass_kg * g / (4.0 * af.kf))  # m g = 4 kf rpm^2


@pytest.fixture(scope="module")
def pb5():
    b, af, cfg = build("pybullet", 5)
    yield b, af, cfg
    b.close()


def test_interface_shapes_and_name(pb5):
    b, _, _ = pb5
    assert b.name == "pybullet"
    assert b.pos_m.shape == (5, 3) and b.quat_xyzw.shape == (5, 4)
    assert b.vel_mps.shape == (5, 3) and b.rates_rps.shape == (5, 3) and b.rpm.shape == (5, 4)
    with pytest.raises(ValueError, match="rpm"):
        b.step(np.zeros((4, 4)))


def test_hover_holds_altitude_for_10_s(pb5):
    b, af, cfg = pb5
    g = float(cfg.physics.gravity_mps2)
    z0 = np.array([30.0, 80.0, 120.0, 200.0, 290.0])
    place(b, np.c_[np.arange(5) * 20.0, np.zeros(5), z0])
    rpm = np.full((5, 4), hover_rpm_by_hand(af, g))
    for _ in range(200):  # 10 s
        b.step(rpm)
    # at >= 30 m the ground-effect lift is kf w^2 (R/4h)^2 < 1e-6 of the weight
    assert np.abs(b.pos_m[:, 2] - z0).max() < 0.01  # issue: within 0.1 m
    assert np.abs(b.pos_m[:, :2] - np.c_[np.arange(5) * 20.0, np.zeros(5)]).max() < 1e-9
    assert np.abs(b.quat_xyzw - LEVEL).max() < 1e-12 and np.abs(b.rates_rps).max() < 1e-12


def test_free_fall_with_rotors_off(pb5):
    b, _, cfg = pb5
    g = float(cfg.physics.gravity_mps2)
    h = float(cfg.physics.dt_s) / int(cfg.physics.substeps)
    place(b, np.c_[np.zeros(5), np.arange(5) * 10.0, np.full(5, 250.0)])
    for _ in range(STEPS_5S):
        b.step(np.zeros((5, 4)))  # no thrust, no drag (drag scales with rotor speed)
    t, n = 5.0, STEPS_5S * int(cfg.physics.substeps)
    np.testing.assert_allclose(b.vel_mps[:, 2], -g * t, atol=1e-9)
    # semi-implicit Euler: z_n = z0 - g h^2 n (n + 1) / 2 = z0 - g t^2/2 - g h t / 2
    np.testing.assert_allclose(b.pos_m[:, 2], 250.0 - g * h * h * n * (n + 1) / 2, atol=1e-8)
    assert np.abs(b.pos_m[:, 2] - (250.0 - g * t * t / 2)).max() <= g * h * t / 2 + 1e-8  # 0.12 m


def test_set_state_of_a_subset(pb5):
    b, _, _ = pb5
    place(b, np.c_[np.arange(5.0), np.zeros(5), np.full(5, 50.0)])
    before = (b.pos_m.copy(), b.quat_xyzw.copy())
    idx = np.array([1, 3])
    q = np.array([[0.0, 0.0, math.sin(0.3), math.cos(0.3)], [math.sin(0.1), 0.0, 0.0, math.cos(0.1)]])
    pos = np.array([[100.0, 200.0, 150.0], [5.0, 6.0, 7.0]])
    vel = np.array([[1.0, -2.0, 0.5], [0.0, 3.0, 0.0]])
    rates = np.array([[0.1, 0.0, -0.2], [0.0, 0.4, 0.0]])
    b.set_state(idx, pos, q, vel, rates)
    np.testing.assert_array_equal(b.pos_m[idx], pos)
    np.testing.assert_allclose(b.quat_xyzw[idx], q, atol=1e-15)
    np.testing.assert_array_equal(b.vel_mps[idx], vel)
    np.testing.assert_array_equal(b.rates_rps[idx], rates)
    others = np.array([0, 2, 4])
    np.testing.assert_array_equal(b.pos_m[others], before[0][others])
    # the new state is the one pybullet integrates: one step without thrust from it
    b.step(np.zeros((5, 4)))
    dt = 0.05
    expect_xy = pos[:, :2] + vel[:, :2] * dt  # no force in x, y with rotors off and no drag
    np.testing.assert_allclose(b.pos_m[idx, :2], expect_xy, atol=1e-9)
    np.testing.assert_allclose(b.pos_m[others, :2], before[0][others, :2], atol=1e-12)


def test_body_rates_are_body_frame(pb5):
    """Spin about body z while body z points along world -y (roll +90 deg)."""
    import pybullet

    b, _, _ = pb5
    roll = np.array([math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4)])
    spin = 2.0  # rad/s about body z, a principal axis: no gyroscopic torque
    k = 5
    b.set_state(np.arange(k), np.c_[np.arange(k) * 10.0, np.zeros(k), np.full(k, 100.0)], np.tile(roll, (k, 1)),
                np.zeros((k, 3)), np.tile([0.0, 0.0, spin], (k, 1)))
    _, w_world = pybullet.getBaseVelocity(b._ids[0], physicsClientId=b._client)
    np.testing.assert_allclose(w_world, [0.0, -spin, 0.0], atol=1e-12)  # R_x(90) e_z = -e_y
    b.step(np.zeros((k, 4)))
    np.testing.assert_allclose(b.rates_rps, np.tile([0.0, 0.0, spin], (k, 1)), atol=1e-9)
    # attitude: q0 * (rotation of spin * dt about body z)
    a = spin * 0.05 / 2
    e = np.array([0.0, 0.0, math.sin(a), math.cos(a)])
    qx, qy, qz, qw = roll
    ex, ey, ez, ew = e
    expect = np.array([qw * ex + qx * ew + qy * ez - qz * ey, qw * ey - qx * ez + qy * ew + qz * ex,
                       qw * ez + qx * ey - qy * ex + qz * ew, qw * ew - qx * ex - qy * ey - qz * ez])
    q = b.quat_xyzw * np.sign(b.quat_xyzw[:, 3:4])
    np.testing.assert_allclose(q, np.tile(expect, (k, 1)), atol=1e-9)


def test_divergence_is_flagged_and_reset(pb5):
    b, _, _ = pb5
    place(b, np.c_[np.arange(5.0), np.zeros(5), np.full(5, 50.0)],
          vel=np.array([[0.0, 0.0, 0.0], [150.0, 0.0, 0.0], [0, 0, 0], [0, 0, 0], [0, 0, 0]]))
    b.step(np.zeros((5, 4)))
    assert b.diverged.tolist() == [False, True, False, False, False]
    np.testing.assert_array_equal(b.pos_m[1], [1.0, 0.0, 50.0])  # pre-step position
    np.testing.assert_array_equal(b.vel_mps[1], 0.0)
    np.testing.assert_array_equal(b.quat_xyzw[1], LEVEL)
    assert np.isfinite(b.pos_m).all()


def test_instances_are_independent_and_deterministic():
    runs = []
    for _ in range(2):
        b1, af, _ = build("pybullet", 2)
        b2, _, _ = build("pybullet", 2)
        place(b1, [[0, 0, 50.0], [10, 0, 50.0]])
        place(b2, [[0, 0, 80.0], [10, 0, 80.0]])
        rpm = np.full((2, 4), af.hover_rpm)
        rpm[:, 0] *= 1.01
        for _ in range(20):
            b1.step(rpm)
        assert np.abs(b2.pos_m[:, 2] - 80.0).max() == 0.0  # b2 never stepped
        runs.append(np.c_[b1.pos_m, b1.quat_xyzw, b1.vel_mps, b1.rates_rps].copy())
        b1.close()
        b2.close()
    np.testing.assert_array_equal(runs[0], runs[1])  # bit for bit
    with pytest.raises(RuntimeError, match="close"):
        b1.step(np.zeros((2, 4)))


# ---- agreement with dyn --------------------------------------------------------------------
def perturbation_rpm(k, m, hover):
    """Scripted open-loop command: 1 s hover, then per-UAV thrust / roll / pitch / yaw waves."""
    if k < 20:
        return np.full((m, 4), hover)
    t = (k - 20) * 0.05
    u = np.arange(m)[:, None]
    thrust = 0.03 * np.sin(1.1 * t + u)
    roll = 0.004 * np.sin(2.0 * t + 0.5 * u)
    pitch = 0.004 * np.cos(1.7 * t + 0.3 * u)
    yaw = 0.05 * np.sin(0.7 * t)
    # X mixer signs (rotor 0 front-left ... 3 front-right): roll +1,+1,-1,-1; pitch -1,+1,+1,-1
    mix = (thrust + roll * np.array([1, 1, -1, -1]) + pitch * np.array([-1, 1, 1, -1])
           + yaw * np.array([-1, 1, -1, 1]))
    return hover * (1.0 + mix)


def run_pair(m, start_pos, command, *overrides, steps=STEPS_5S):
    """Run dyn and pybullet side by side; returns arrays (2, steps, m, 13) and h."""
    out = []
    for name in ("dyn", "pybullet"):
        b, af, cfg = build(name, m, *overrides)
        place(b, start_pos)
        traj = []
        for k in range(steps):
            b.step(command(k, b, af, cfg))
            traj.append(np.c_[b.pos_m, b.quat_xyzw * np.sign(b.quat_xyzw[:, 3:4]), b.vel_mps, b.rates_rps])
        assert not b.diverged.any()
        b.close()
        out.append(np.array(traj))
    h = float(cfg.physics.dt_s) / int(cfg.physics.substeps)
    return np.array(out), h


def assert_agree(traj, h, v0, tol=1e-6, pos_extra_m=1e-6):
    dyn, pyb = traj
    np.testing.assert_allclose(pyb[..., 3:7], dyn[..., 3:7], atol=tol)  # attitude
    np.testing.assert_allclose(pyb[..., 7:10], dyn[..., 7:10], atol=tol)  # velocity m/s
    np.testing.assert_allclose(pyb[..., 10:13], dyn[..., 10:13], atol=tol)  # body rates rad/s
    bound = h / 2 * np.abs(dyn[..., 7:10] - v0) + pos_extra_m  # integrator gap, see module docstring
    assert (np.abs(pyb[..., :3] - dyn[..., :3]) <= bound).all()


def test_agree_with_dyn_on_rpm_perturbations_5s():
    m = 4
    start = [[0.0, 0.0, 60.0], [50.0, 0.0, 60.0], [100.0, 0.0, 150.0], [150.0, 0.0, 250.0]]
    traj, h = run_pair(m, start, lambda k, b, af, cfg: perturbation_rpm(k, m, af.hover_rpm))
    assert_agree(traj, h, 0.0)
    dyn = traj[0]
    speed = np.linalg.norm(dyn[-1, :, 7:10], axis=1)
    assert speed.min() > 1.0  # the sequence really moves every UAV (not a hover-only check)
    assert np.abs(traj[1, -1, :, :3] - dyn[-1, :, :3]).max() < 0.1  # the stated bound, in metres


def test_agree_with_dyn_in_ground_effect_5s():
    """Low over the ground (no ground plane): per-prop ground effect with tilt, both backends.

    Here the force depends on height with gradient ``-2 f_ge / h``, so the integrators'
    position gap (``h/2 dv``, ~1e-4 m) becomes a small force gap that the attitude loop
    does not damp (open loop): measured <= 5e-3 m/s, 5e-3 rad/s, 0.013 m after 5 s at
    0.3-1 m; stated tolerance 0.02 (m/s, rad/s, quaternion) and the position gap bound + 0.02 m.
    """
    m = 3
    z0 = np.array([0.3, 0.6, 1.0])
    start = np.c_[np.arange(m) * 10.0, np.zeros(m), z0]

    def command(k, b, af, cfg):
        hover = np.full((m, 4), af.hover_rpm)
        return hover if k < 10 else hover + 0.2 * (perturbation_rpm(k + 10, m, af.hover_rpm) - hover)

    traj, h = run_pair(m, start, command)
    assert_agree(traj, h, 0.0, tol=0.02, pos_extra_m=0.02)
    # first step at hover rpm, level: extra lift 4 kf w^2 c (R / 4 z0)^2 = m g c (R / 4 z0)^2
    cfg = compose(["physics=pybullet"])
    af = Airframe.from_config(cfg.physics)
    a_ge = float(cfg.physics.gravity_mps2) * af.gnd_eff_coeff * (af.prop_radius_m / (4.0 * z0)) ** 2
    for backend in traj:
        np.testing.assert_allclose(backend[0, :, 9], a_ge * 0.05, rtol=0.02)  # v_z after 0.05 s


def test_agree_with_dyn_closed_loop_velocity_commands_5s():
    """The cascaded PID flies both backends through +x, -y and +z cruise segments."""
    m = 3

    def command(k, b, af, cfg):
        if not hasattr(b, "_pid"):
            c = cfg.physics
            b._pid = CascadedPID(c.controller, af, float(c.gravity_mps2), float(c.dt_s), m, bool(c.use_numba))
        cruise = float(cfg.physics.controller.cruise_speed_mps)
        v = np.zeros((m, 3))
        if k < 40:
            v[:, 0] = cruise
        elif k < 70:
            v[:, 1] = -cruise
        else:
            v[:, 2] = float(cfg.physics.controller.climb_speed_mps)
        return b._pid(b.vel_mps, b.quat_xyzw, b.rates_rps, v).copy()

    traj, h = run_pair(m, [[100.0, 500.0, 100.0], [300.0, 500.0, 150.0], [500.0, 500.0, 200.0]], command)
    assert_agree(traj, h, 0.0)
    assert traj[0, 39, :, 7].min() > 5.0  # it did cruise along +x


def test_no_ground_effect_when_upside_down():
    """Inverted at 0.5 m and hover rpm: thrust points down, no ground-effect lift: a_z = -2 g."""
    b, af, cfg = build("pybullet", 2, "physics.drag=false")  # isolate thrust and ground effect
    g = float(cfg.physics.gravity_mps2)
    inverted = np.tile([1.0, 0.0, 0.0, 0.0], (2, 1))  # 180 deg roll
    place(b, [[0.0, 0.0, 0.5], [10.0, 0.0, 0.5]], quat=inverted)
    b.step(np.full((2, 4), hover_rpm_by_hand(af, g)))
    np.testing.assert_allclose(b.vel_mps[:, 2], -2.0 * g * 0.05, rtol=1e-9)
    b.close()


def test_no_collisions_between_uavs_and_no_ground_plane(pb5):
    """Overlapping collision discs do not push apart; z = 0 is not a floor (airspace events)."""
    b, af, cfg = pb5
    g = float(cfg.physics.gravity_mps2)
    pos = np.array([[0.0, 0.0, 100.0], [0.1, 0.0, 100.0], [0.0, 0.1, 100.05], [50.0, 0.0, 0.5], [60.0, 0.0, 0.5]])
    place(b, pos)
    rpm = np.full((5, 4), hover_rpm_by_hand(af, g))
    rpm[3:] = 0.0  # the last two fall through z = 0
    for _ in range(20):  # 1 s
        b.step(rpm)
    np.testing.assert_allclose(b.pos_m[:3], pos[:3], atol=1e-6)  # discs of radius 0.35 m overlap
    h, n = 0.05 / int(cfg.physics.substeps), 20 * int(cfg.physics.substeps)
    np.testing.assert_allclose(b.pos_m[3:, 2], 0.5 - g * h * h * n * (n + 1) / 2, atol=1e-8)  # ~ -4.4 m
