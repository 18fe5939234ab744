"""QuadSwarm: events, crash reporting, respawn, reproducibility, substep choice."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hetnet_uav.config import compose
from hetnet_uav.sim.swarm import QuadSwarm


def _swarm(m=5, seed=0, *overrides):
    cfg = compose([f"scenario.num_uavs={m}", *overrides])
    return QuadSwarm(cfg.physics, cfg.scenario, seed=seed)


def _fly(sw, steps, rng):
    """Random primitives (switched every 0.5 s), crashed UAVs respawned; returns a byte trace."""
    trace = []
    for k in range(steps):
        if k % 10 == 0:
            prim = rng.integers(0, sw.num_primitives, sw.num_uavs)
        st = sw.step(prim)
        trace.append(sw.pos_m.tobytes() + sw.quat_xyzw.tobytes() + st.a_mot.tobytes() + st.crashed.tobytes())
        if st.crashed.any():
            sw.respawn(np.nonzero(st.crashed)[0])
    return trace


def test_simstep_fields_and_shapes():
    sw = _swarm(6)
    assert sw.num_primitives == len(sw.primitive_names) == 7
    st = sw.step(np.zeros(6, dtype=int))
    assert st.a_mot.shape == (6, 4) and np.all(np.abs(st.a_mot) <= 1.0)
    for name in ("separation", "ground", "out_of_bounds", "obstacle", "flipped", "crashed", "reached"):
        arr = getattr(st, name)
        assert arr.shape == (6,) and arr.dtype == bool, name
    assert st.separation_pairs.shape[1] == 2 and st.dist_to_target_m.shape == (6,)
    np.testing.assert_allclose(st.dist_to_target_m, np.linalg.norm(sw.pos_m - sw.target_m, axis=1))
    with pytest.raises(ValueError):
        sw.pos_m[0, 0] = 1.0  # read-only view


def test_same_seed_gives_bit_identical_trajectories():
    a = _fly(_swarm(8, seed=42), 300, np.random.default_rng(1))
    b = _fly(_swarm(8, seed=42), 300, np.random.default_rng(1))
    assert a == b
    c = _fly(_swarm(8, seed=43), 300, np.random.default_rng(1))
    assert a != c
    sw = _swarm(8, seed=42)
    sw.reset(seed=42)
    assert _fly(sw, 300, np.random.default_rng(1)) == a  # reset(seed) re-seeds


@pytest.mark.parametrize("use_numba", ["true", "false"])
def test_events_on_crafted_states(use_numba):
    sw = _swarm(6, 0, f"physics.use_numba={use_numba}", "scenario.obstacles=[{min_m:[400,400,0],max_m:[450,450,120]}]")
    upside_down = [1.0, 0.0, 0.0, 0.0]  # 180 deg about x: tilt > 90 deg
    tilted_80 = [math.sin(math.radians(40)), 0.0, 0.0, math.cos(math.radians(40))]
    pos = [[100, 100, 100], [103, 100, 100], [500, 500, 0.05], [998.5, 500, 100], [420, 420, 50], [700, 500, 100]]
    quat = [[0, 0, 0, 1], [0, 0, 0, 1], [0, 0, 0, 1], upside_down, [0, 0, 0, 1], tilted_80]
    vel = [[0, 0, 0], [0, 0, 0], [0, 0, -20], [40, 0, 0], [0, 0, 0], [0, 0, 0]]
    sw.set_state(np.arange(6), pos, quat, vel, target_m=[[100, 100, 100.5]] + [[0, 0, 0]] * 5)
    st = sw.step(np.zeros(6, dtype=int))
    assert st.separation.tolist() == [True, True, False, False, False, False]
    assert st.separation_pairs.tolist() == [[0, 1]]
    assert st.ground.tolist() == [False, False, True, False, False, False]  # 0.05 m, falling 20 m/s
    assert st.out_of_bounds.tolist() == [False, False, False, True, False, False]  # 998.5 m + 40 m/s * 0.05 s > 1000 m
    assert st.obstacle.tolist() == [False, False, False, False, True, False]
    assert st.flipped[3] and not st.flipped[5]  # 80 deg tilt is not a flip
    assert st.crashed.tolist() == [True, True, True, True, True, False]
    assert st.reached[0] and not st.reached[5]


def test_flipped_or_diverging_uav_is_a_crash_not_nan():
    sw = _swarm(3, 0, "physics.controller.mode=rpm_pattern")
    names = sw.primitive_names
    roll = np.array([names.index("+y")] * 3)  # held roll pattern: open loop, the UAV rolls over
    flipped_at = None
    for k in range(200):
        st = sw.step(roll)
        assert np.isfinite(sw.pos_m).all() and np.isfinite(sw.quat_xyzw).all()
        if st.flipped.all():
            flipped_at = k
            break
    assert flipped_at is not None and st.crashed.all()
    sw2 = _swarm(3, 0)
    sw2.backend.rates_rps[1] = np.nan  # a numerical blow-up
    st = sw2.step(np.zeros(3, dtype=int))
    assert st.flipped.tolist() == [False, True, False] and st.crashed[1]
    assert np.isfinite(sw2.pos_m).all() and np.isfinite(st.dist_to_target_m).all()


def test_respawn_keeps_others_and_separation():
    sw = _swarm(30, 3)
    for _ in range(20):
        sw.step(np.ones(30, dtype=int))
    before = sw.pos_m.copy()
    idx = np.array([2, 7, 29])
    sw.respawn(idx)
    keep = np.setdiff1d(np.arange(30), idx)
    np.testing.assert_array_equal(sw.pos_m[keep], before[keep])
    np.testing.assert_array_equal(sw.pos_m[idx], sw.spawn_m[idx])
    np.testing.assert_allclose(sw.vel_mps[idx], 0.0)
    d = np.sqrt(((sw.pos_m[:, None] - sw.pos_m[None]) ** 2).sum(-1)) + np.eye(30) * 1e9
    assert d[idx].min() >= sw.airspace.d_safe_m
    t = sw.target_m
    dt = np.sqrt(((t[:, None] - t[None]) ** 2).sum(-1)) + np.eye(30) * 1e9
    assert dt.min() >= sw.airspace.d_safe_m


def test_numba_and_numpy_swarms_agree():
    rng_a, rng_b = np.random.default_rng(4), np.random.default_rng(4)
    a = _swarm(5, 9, "physics.use_numba=true")
    b = _swarm(5, 9, "physics.use_numba=false")
    _fly(a, 60, rng_a)
    _fly(b, 60, rng_b)
    np.testing.assert_allclose(a.pos_m, b.pos_m, atol=1e-6)


def test_substep_choice_is_converged_and_stable():
    """Why physics.substeps = 10 (200 Hz): the closed-loop trajectory under switching
    primitives is within 0.1 m of a 200-substep reference over 5 s (1st-order scheme,
    error ~ 1/substeps), and stable at every tested count."""
    def run(sub):
        sw = _swarm(7, 3, f"physics.substeps={sub}")
        rng = np.random.default_rng(1)
        prims = np.repeat(rng.integers(0, 7, (10, 7)), 10, axis=0)
        out = []
        for p in prims:
            st = sw.step(p)
            assert not st.flipped.any()
            out.append(sw.pos_m.copy())
        return np.array(out)

    ref = run(200)
    default = compose([]).physics.substeps
    err = {s: np.abs(run(s) - ref).max() for s in (1, default // 2, default)}
    assert err[default] < 0.1
    assert err[default] < err[default // 2] < err[1] < 2.0  # converging as substeps grow
