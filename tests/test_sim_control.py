"""The batched cascaded PID and the motion primitives."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hetnet_uav.config import compose
from hetnet_uav.sim.airframe import Airframe
from hetnet_uav.sim.backends import make_backend
from hetnet_uav.sim.control import CascadedPID
from hetnet_uav.sim.primitives import PrimitiveTable, parse_primitive

SETTLING_S = 3.0  # stated settling time for a 12 m/s step from hover (tilt-limited acceleration)


def _rig(m, use_numba=True, overrides=()):
    cfg = compose([f"scenario.num_uavs={m}", f"physics.use_numba={str(use_numba).lower()}", *overrides])
    af = Airframe.from_config(cfg.physics)
    b = make_backend(cfg.physics, af, m)
    c = CascadedPID(cfg.physics.controller, af, cfg.physics.gravity_mps2, cfg.physics.dt_s, m, use_numba)
    return cfg, af, b, c


@pytest.mark.parametrize("use_numba", [True, False], ids=["numba", "numpy"])
def test_velocity_commands_are_tracked_within_10_percent_after_settling(use_numba):
    cfg, af, b, c = _rig(6, use_numba)
    cruise, climb = cfg.physics.controller.cruise_speed_mps, cfg.physics.controller.climb_speed_mps
    assert 10.0 <= cruise <= 15.0  # aerial-highway speeds
    s = cruise / math.sqrt(2)
    v_cmd = np.array([[cruise, 0, 0], [0, -cruise, 0], [0, 0, climb], [0, 0, -climb], [s, s, 0], [0, 0, 0.0]])
    b.set_state(np.arange(6), [[200, 200, 150]] * 6, [[0, 0, 0, 1]] * 6, np.zeros((6, 3)), np.zeros((6, 3)))
    n = int(8.0 / 0.05)
    for k in range(n):
        rpm = c(b.vel_mps, b.quat_xyzw, b.rates_rps, v_cmd)
        assert np.isfinite(rpm).all() and rpm.min() >= 0.0 and rpm.max() <= af.max_rpm
        b.step(rpm)
        t = (k + 1) * 0.05
        if t >= SETTLING_S:
            err = np.linalg.norm(b.vel_mps - v_cmd, axis=1)
            ref = np.maximum(np.linalg.norm(v_cmd, axis=1), 1.0)  # hover: within 0.1 m/s
            assert (err <= 0.1 * ref).all(), (t, b.vel_mps)


def test_controller_never_returns_nan_or_rpm_outside_the_motor_range():
    m = 64
    cfg, af, b, c = _rig(m)
    rng = np.random.default_rng(3)
    q = rng.normal(size=(m, 4))  # arbitrary attitudes, upside down included
    b.set_state(np.arange(m), rng.uniform(50, 250, (m, 3)), q, rng.normal(0, 15, (m, 3)), rng.normal(0, 5, (m, 3)))
    names = PrimitiveTable(cfg.physics.controller)
    for k in range(100):
        v_cmd = names.velocity_mps[rng.integers(0, len(names), m)]
        if k == 50:
            v_cmd = rng.normal(0, 1e3, (m, 3))  # absurd set-points too
        rpm = c(b.vel_mps, b.quat_xyzw, b.rates_rps, v_cmd)
        assert np.isfinite(rpm).all()
        assert rpm.min() >= 0.0 and rpm.max() <= af.max_rpm
        b.step(rpm)
        assert np.isfinite(b.pos_m).all() and np.isfinite(b.quat_xyzw).all()


def test_numba_and_numpy_controllers_agree():
    m = 16
    rng = np.random.default_rng(11)
    state = (rng.normal(0, 5, (m, 3)), rng.normal(size=(m, 4)), rng.normal(0, 2, (m, 3)))
    v_cmd = rng.normal(0, 8, (m, 3))
    out = []
    for nb in (True, False):
        _, _, _, c = _rig(m, nb)
        q = state[1] / np.linalg.norm(state[1], axis=1, keepdims=True)
        r1 = c(state[0], q, state[2], v_cmd).copy()
        r2 = c(state[0], q, state[2], v_cmd * 0.5).copy()  # integral state carried over
        out.append(np.concatenate([r1, r2, c.integral], axis=1))
    np.testing.assert_allclose(out[0], out[1], rtol=1e-9, atol=1e-6)


def test_primitive_names_and_velocity_set_points():
    np.testing.assert_array_equal(parse_primitive("+x-z"), [1, 0, -1])
    np.testing.assert_array_equal(parse_primitive("hover"), [0, 0, 0])
    with pytest.raises(ValueError, match="unknown primitive"):
        parse_primitive("up")
    cfg = compose([])
    t = PrimitiveTable(cfg.physics.controller)
    assert t.names[:7] == ["hover", "+x", "-x", "+y", "-y", "+z", "-z"]
    v, w = cfg.physics.controller.cruise_speed_mps, cfg.physics.controller.climb_speed_mps
    np.testing.assert_allclose(t.velocity_mps[:7], [[0, 0, 0], [v, 0, 0], [-v, 0, 0], [0, v, 0], [0, -v, 0],
                                                    [0, 0, w], [0, 0, -w]])
    t2 = PrimitiveTable(compose(["physics.controller.primitives=[hover,+x+y]"]).physics.controller)
    np.testing.assert_allclose(np.hypot(*t2.velocity_mps[1, :2]), v)  # diagonal at cruise speed
    with pytest.raises(ValueError, match="ids must lie"):
        t.check(np.array([0, 7]), 2)


def test_rpm_pattern_mode_is_a_direct_a_mot_pattern():
    from hetnet_uav.sim.swarm import QuadSwarm

    cfg = compose(["scenario.num_uavs=4", "physics.controller.mode=rpm_pattern",
                   "physics.controller.rpm_pattern_delta=0.2"])
    sw = QuadSwarm(cfg.physics, cfg.scenario, seed=0)
    af = sw.airframe
    names = sw.primitive_names
    ids = np.array([names.index(n) for n in ("hover", "+z", "+x", "-y")])
    step = sw.step(ids)
    d = 0.2
    expected = np.array([[0, 0, 0, 0], [d, d, d, d], [-d, d, d, -d], [d, d, -d, -d]])
    np.testing.assert_allclose(step.a_mot, expected, atol=1e-12)
    # a_mot = (rpm - hover) / (max - hover)  <=>  rpm = hover + a (max - hover)
    np.testing.assert_allclose(sw.rpm, af.hover_rpm + expected * (af.max_rpm - af.hover_rpm), rtol=1e-12)
    # +z: thrust (hover + d (max - hover))^2 kf * 4 > m g -> climbs
    for _ in range(10):
        sw.step(ids)
    assert sw.vel_mps[1, 2] > 0.5
    assert sw.vel_mps[2, 0] > 0  # +x pattern pitches the nose down, accelerating east
