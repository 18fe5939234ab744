"""Airspace geometry: separation, boundaries, obstacles and mission sampling."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from hetnet_uav.config import compose
from hetnet_uav.sim.airspace import Airspace

D_SAFE = 5.0  # Table I


def _airspace(*overrides):
    return Airspace(compose(list(overrides)).scenario)


def test_separation_is_exact_on_crafted_positions():
    sp = _airspace()
    assert sp.d_safe_m == D_SAFE
    pos = np.array([
        [100.0, 100.0, 100.0],  # 0
        [104.999, 100.0, 100.0],  # 1: 4.999 m from 0 -> violation
        [100.0, 105.0, 100.0],  # 2: exactly 5 m from 0 -> not (strict <)
        [300.0, 300.0, 100.0],  # 3
        [303.0, 304.0, 100.0],  # 4: 3-4-5 triangle, exactly 5 m -> not
        [303.0, 304.0, 99.0],  # 5: 1 m below 4 -> violation (4, 5)
        [600.0, 600.0, 200.0],  # 6: alone
    ])
    violating, pairs = sp.separation(pos)
    # brute force over all pairs, written out here
    expected = sorted((i, j) for i, j in itertools.combinations(range(len(pos)), 2)
                      if np.sqrt(((pos[i] - pos[j]) ** 2).sum()) < D_SAFE)
    assert expected == [(0, 1), (4, 5)]
    assert sorted(map(tuple, pairs.tolist())) == expected
    assert violating.tolist() == [True, True, False, False, True, True, False]
    d = sp.pairwise_distance_m(pos)
    assert d[3, 4] == 5.0 and d[0, 2] == 5.0 and np.allclose(d, d.T) and np.all(np.diag(d) == 0)


def test_ground_out_of_bounds_and_obstacles():
    sp = _airspace("scenario.obstacles=[{min_m:[400,400,0],max_m:[450,450,120]}]")
    pos = np.array([[10, 10, 0.0], [10, 10, 0.01], [-0.1, 500, 100], [500, 1000.1, 100], [500, 500, 300.1],
                    [500, 500, 300.0], [420, 430, 119.0], [420, 430, 121.0]])
    assert sp.ground(pos).tolist() == [True, False, False, False, False, False, False, False]
    assert sp.out_of_bounds(pos).tolist() == [False, False, True, True, True, False, False, False]
    assert sp.in_obstacle(pos).tolist() == [False, False, False, False, False, False, True, False]


@pytest.mark.parametrize("layout", ["corridor", "uniform"])
@pytest.mark.parametrize("m", [30, 300])
def test_spawns_and_targets_are_valid(layout, m):
    cfg = compose([f"scenario.mission_layout={layout}", "scenario.obstacles=[{min_m:[450,450,0],max_m:[550,550,150]}]"])
    s = cfg.scenario
    sp = Airspace(s)
    spawn, target = sp.sample_missions(np.random.default_rng(0), m)
    assert spawn.shape == target.shape == (m, 3)
    for pts in (spawn, target):
        d = np.sqrt(((pts[:, None] - pts[None]) ** 2).sum(-1)) + np.eye(m) * 1e9
        assert d.min() >= s.d_safe_m  # never closer than d_safe; targets unique
        assert (pts[:, 2] >= s.min_altitude_m).all() and (pts[:, 2] <= s.max_altitude_m).all()
        assert (pts[:, :2] >= s.edge_margin_m).all()
        assert (pts[:, 0] <= s.airspace_size_m[0] - s.edge_margin_m).all()
        assert (pts[:, 1] <= s.airspace_size_m[1] - s.edge_margin_m).all()
        assert not sp.in_obstacle(pts).any()
        if layout == "corridor":
            assert (np.abs(pts[:, 1] - s.airspace_size_m[1] / 2) <= s.corridor_width_m / 2).all()
    dist = np.linalg.norm(target - spawn, axis=1)
    assert (dist >= s.min_mission_distance_m).all() and (dist <= s.max_mission_distance_m).all()


def test_new_missions_avoid_uavs_already_flying():
    sp = _airspace("scenario.mission_layout=corridor", "scenario.corridor_width_m=20",
                   "scenario.min_altitude_m=100", "scenario.max_altitude_m=110")
    rng = np.random.default_rng(1)
    # a dense wall of flying UAVs every 4 m along the corridor's centre line
    flying = np.stack([np.arange(20, 981, 4.0), np.full(241, 500.0), np.full(241, 105.0)], axis=1)
    spawn, target = sp.sample_missions(rng, 40, avoid_pos_m=flying, avoid_target_m=flying)
    d = np.sqrt(((spawn[:, None] - flying[None]) ** 2).sum(-1))
    assert d.min() >= D_SAFE
    dt = np.sqrt(((target[:, None] - flying[None]) ** 2).sum(-1))
    assert dt.min() >= D_SAFE


def test_impossible_packing_fails_clearly():
    sp = _airspace("scenario.mission_layout=corridor", "scenario.corridor_width_m=4", "scenario.min_altitude_m=100",
                   "scenario.max_altitude_m=101", "scenario.d_safe_m=50")
    with pytest.raises(RuntimeError, match="too crowded"):
        sp.sample_missions(np.random.default_rng(0), 100)
