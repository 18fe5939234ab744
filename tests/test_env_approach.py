"""Closest approach, the safety objective's earlier danger signal and the observation groups
built on it, against numbers worked out by hand.

Geometry: UAV 0 at the origin flying +x at 12 m/s, UAV 1 at (24, 3, 0) m flying -x at 12 m/s.
Relative position r = (24, 3, 0) m, relative velocity v = (-24, 0, 0) m/s:
t* = -r.v / |v|^2 = 576 / 576 = 1 s, miss distance d* = |r + v t*| = |(0, 3, 0)| = 3 m.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from omegaconf import OmegaConf

from hetnet_uav.config import compose
from hetnet_uav.env.approach import approach_danger, closest_approach, primitive_clearance
from hetnet_uav.env.core import SwarmEnv
from hetnet_uav.env.observation import ObservationBuilder, ObservationInputs

POS = np.array([[0.0, 0.0, 0.0], [24.0, 3.0, 0.0], [400.0, 400.0, 0.0]])
VEL = np.array([[12.0, 0.0, 0.0], [-12.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
IDX = np.array([[1, 2], [0, 2], [0, 1]])
PRESENT = np.array([[True, False], [True, False], [False, False]])  # UAV 2 is beyond the sensing range
# hover, +x, -x, +y, -y, +z, -z at 12 m/s horizontal, 4 m/s vertical (physics.controller)
PRIMITIVES = np.array([[0, 0, 0], [12, 0, 0], [-12, 0, 0], [0, 12, 0], [0, -12, 0], [0, 0, 4], [0, 0, -4.0]])


def test_head_on_closest_approach_by_hand():
    t, d = closest_approach(POS, VEL, IDX, PRESENT, horizon_s=2.0)
    assert t[0, 0] == pytest.approx(1.0) and d[0, 0] == pytest.approx(3.0)
    assert t[1, 0] == pytest.approx(1.0) and d[1, 0] == pytest.approx(3.0)  # symmetric
    assert t[0, 1] == 0.0 and math.isinf(d[0, 1])  # absent neighbour
    assert np.isinf(d[2]).all()
    # a horizon shorter than t*: the closest approach inside it is at the horizon
    t, d = closest_approach(POS, VEL, IDX, PRESENT, horizon_s=0.5)
    assert t[0, 0] == pytest.approx(0.5) and d[0, 0] == pytest.approx(math.hypot(12.0, 3.0))
    # T_h = 0: the distance now
    t, d = closest_approach(POS, VEL, IDX, PRESENT, horizon_s=0.0)
    assert d[0, 0] == pytest.approx(math.hypot(24.0, 3.0))
    # rows: the same numbers for a subset
    t, d = closest_approach(POS, VEL, IDX, PRESENT, horizon_s=2.0, rows=np.array([1]))
    assert d.shape == (1, 2) and d[0, 0] == pytest.approx(3.0)


def test_danger_weights_depth_by_urgency():
    t, d = closest_approach(POS, VEL, IDX, PRESENT, horizon_s=2.0)
    # reach 3 d_safe = 15 m: (1 - 3 / 15) (1 - 1 s / 2 s) = 0.8 x 0.5
    assert approach_danger(t, d, reach_m=15.0, horizon_s=2.0)[0] == pytest.approx(0.4)
    assert approach_danger(t, d, reach_m=15.0, horizon_s=2.0)[2] == 0.0
    # T_h = 0 is the Warning zone depth of RewardModel.proximity: (1 - 24.19 / 15)+ = 0
    t0, d0 = closest_approach(POS, VEL, IDX, PRESENT, horizon_s=0.0)
    assert approach_danger(t0, d0, 15.0, 0.0)[0] == 0.0
    close = POS.copy()
    close[1] = [6.0, 0.0, 0.0]
    t0, d0 = closest_approach(close, VEL, IDX, PRESENT, horizon_s=0.0)
    assert approach_danger(t0, d0, 15.0, 0.0)[0] == pytest.approx(1 - 6 / 15)


def test_primitive_clearance_by_hand():
    miss = primitive_clearance(POS, VEL, IDX, PRESENT, PRIMITIVES, horizon_s=2.0)
    # hover: v = (-12, 0, 0), t* = 288 / 144 = 2 s -> 3 m; +x: 3 m at 1 s; -x: same velocity, |r|
    # +y: v = (-12, -12, 0), t* = 324 / 288 = 1.125 s, gap (10.5, -10.5, 0); -y: t* = 0.875 s, gap (13.5, 13.5, 0)
    # +z: v = (-12, 0, -4), t* = 288 / 160 = 1.8 s, gap (2.4, 3, -7.2)
    expected = [3.0, 3.0, math.hypot(24, 3), math.hypot(10.5, 10.5), math.hypot(13.5, 13.5),
                math.sqrt(2.4**2 + 9 + 7.2**2), math.sqrt(2.4**2 + 9 + 7.2**2)]
    assert miss[0] == pytest.approx(expected)
    assert np.isinf(miss[2]).all()  # no observed neighbour


def test_observation_groups_read_the_hand_computed_numbers():
    cfg = compose([])
    oc = OmegaConf.merge(cfg.env.observation, {"neighbour_approach": True, "primitive_clearance": True,
                                               "num_neighbours": 2})
    b = ObservationBuilder(oc, [1000.0, 1000.0, 300.0], 2, primitive_velocity_mps=PRIMITIVES, d_safe_m=5.0)
    pos = POS + [100.0, 100.0, 100.0]
    x = ObservationInputs(
        pos_m=pos, vel_mps=VEL, target_m=pos + [100.0, 0.0, 0.0], serving=np.zeros(3, dtype=int),
        wr_mbps=np.zeros(3), sinr_db=np.zeros((3, 2)), rsrp_dbm=np.full((3, 2), -80.0), load=np.array([1, 2]),
        quota=np.array([5, 5]), alpha=np.tile([0.6, 0.2, 0.2], (3, 1)), directive=np.zeros(3, dtype=int),
        quat_xyzw=np.tile([0, 0, 0, 1.0], (3, 1)), rates_rps=np.zeros((3, 3)),
    )
    o = b.build(x)
    col = {nm: i for i, nm in enumerate(b.feature_names())}
    assert o[0, col["nb0_miss"]] == pytest.approx(3.0 / 50.0)  # d* / sensing range
    assert o[0, col["nb0_t_cpa"]] == pytest.approx(0.5)  # 1 s / 2 s
    assert o[0, col["nb1_miss"]] == 1.0 and o[0, col["nb1_t_cpa"]] == 0.0  # absent
    # clearance / (3 d_safe = 15 m), saturating at 1
    assert o[0, col["clear_p1"]] == pytest.approx(3.0 / 15.0)
    assert o[0, col["clear_p3"]] == pytest.approx(min(math.hypot(10.5, 10.5) / 15.0, 1.0))
    assert o[0, col["clear_p2"]] == 1.0 and (o[2, [col[f"clear_p{p}"] for p in range(7)]] == 1.0).all()
    # the rows path gives the same rows
    assert np.array_equal(b.build(x, rows=np.array([1, 0])), o[[1, 0]])


def _head_on_env(*overrides):
    """Two UAVs on the head-on course above, 24 m apart (beyond the 15 m Warning zone)."""
    env = SwarmEnv(compose(["scenario.num_uavs=2", "scenario.num_tbs=1", "train=smoke", *overrides]))
    env.reset(seed=0)
    start = np.array([[300.0, 500.0, 120.0], [324.0, 503.0, 120.0]])
    env.swarm.set_state([0, 1], pos_m=start, vel_mps=VEL[:2], target_m=start + [[200.0, 0, 0], [-200.0, 0, 0]])
    return env


def _step(env, first: str, second: str):
    names = env.primitive_names
    a = np.array([names.index(first), names.index(second)]) * env.num_nodes + env.num_nodes - 1
    _, r_vec, terminated, _, _ = env.step(a)
    assert not terminated.any()
    return r_vec[:, 2]


def test_state_term_feels_the_predicted_approach_before_the_warning_zone():
    """proximity_horizon_s = 2 s: after one 0.05 s step at the same velocities t* = 0.95 s and
    d* = 3 m, so the Warning-zone term is -10 (1 - 3 / 15)(1 - 0.95 / 2) = -4.2; with the distance
    now (proximity_horizon_s = 0) it is 0 at 22.8 m."""
    off = "env.reward.approach_penalty=0"
    early = _step(_head_on_env(off, "env.reward.proximity_horizon_s=2.0"), "+x", "-x")
    assert early == pytest.approx([-4.2, -4.2], abs=0.15)
    assert _step(_head_on_env(off, "env.reward.proximity_horizon_s=0.0"), "+x", "-x") == pytest.approx([0, 0])


def test_action_term_prices_the_chosen_primitive_at_once():
    """Default safety objective (Warning zone at the distance now: 0 at 22.8 m). Holding course
    (+x at 12 m/s, the velocity now): t* = 1 s, d* = 3 m, danger (1 - 3 / 15)(1 - 1 / 2) = 0.4,
    -30 x 0.4 = -12. Turning back (-x, the neighbour's velocity): no closing, 0. Hovering: the
    neighbour closes at 12 m/s, t* = 24 / 12 = 2 s = T_h, urgency 0."""
    r = _step(_head_on_env(), "+x", "-x")
    assert r == pytest.approx([-12.0, -12.0], rel=1e-6)
    # UAV 0 turns back; UAV 1 holds its course at UAV 0, which still flies +x now: t* = 1 s, d* = 3 m
    assert _step(_head_on_env(), "-x", "-x") == pytest.approx([0.0, -12.0], abs=1e-6)
    assert _step(_head_on_env(), "hover", "+x") == pytest.approx([0.0, 0.0], abs=1e-9)
    off = _step(_head_on_env("env.reward.approach_closing_only=false"), "-x", "-x")
    assert off[0] == pytest.approx(0.0)  # t* = 0, d* = 24.2 m: beyond the reach either way


def _random_neighbours(m, k):
    """A random swarm of m UAVs with k listed neighbours each (some absent): rng and the arrays."""
    rng = np.random.default_rng(m)
    pos = rng.uniform(0.0, 50.0, (m, 3))
    vel = rng.normal(0.0, 8.0, (m, 3))
    idx = rng.integers(-1, m, (m, k))
    present = rng.random((m, k)) < 0.8
    return rng, pos, vel, idx, present


@pytest.mark.parametrize("m,k", [(1, 4), (3, 2), (40, 4), (1000, 6)])
def test_compiled_primitive_clearance_equals_the_numpy_reference(m, k):
    from hetnet_uav.env.approach import primitive_clearance_reference

    rng, pos, vel, idx, present = _random_neighbours(m, k)
    fast = primitive_clearance(pos, vel, idx, present, PRIMITIVES, 2.0)
    ref = primitive_clearance_reference(pos, vel, idx, present, PRIMITIVES, 2.0)
    assert np.array_equal(np.isinf(fast), np.isinf(ref))
    np.testing.assert_allclose(fast[np.isfinite(ref)], ref[np.isfinite(ref)], rtol=1e-12, atol=1e-9)
    rows = np.array([m - 1, 0])
    np.testing.assert_array_equal(primitive_clearance(pos, vel, idx, present, PRIMITIVES, 2.0, rows), fast[rows])


@pytest.mark.parametrize("m,k", [(1, 4), (3, 2), (40, 4), (1000, 6)])
def test_compiled_closest_approach_equals_the_numpy_reference(m, k):
    from hetnet_uav.env.approach import closest_approach_reference

    rng, pos, vel, idx, present = _random_neighbours(m, k)
    rows = np.arange(m)[::-1].copy()
    mine = PRIMITIVES[rng.integers(0, 7, m)]  # the chosen primitives' set-points (the action term)
    for kwargs in ({}, {"rows": rows}, {"own_vel_mps": mine}):
        t, d = closest_approach(pos, vel, idx, present, 2.0, **kwargs)
        t_ref, d_ref = closest_approach_reference(pos, vel, idx, present, 2.0, **kwargs)
        np.testing.assert_allclose(t, t_ref, rtol=1e-12, atol=1e-12)
        assert np.array_equal(np.isinf(d), np.isinf(d_ref))
        np.testing.assert_allclose(d[np.isfinite(d_ref)], d_ref[np.isfinite(d_ref)], rtol=1e-12, atol=1e-9)
