"""Uniform-grid (cell list) neighbour searches against brute force on random and crafted swarms.

Every grid kernel must give exactly the brute-force answer: the K nearest neighbours
(order, ties to the lower index, padding), the separation pairs (and their order) and the
spacing rule of mission sampling. Lattice positions make distances exact, so ties are real.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from hetnet_uav.config import compose
from hetnet_uav.env.kernels import k_nearest_kernel
from hetnet_uav.env.neighbours import nearest_neighbours, nearest_neighbours_compiled
from hetnet_uav.sim import kernels as sk
from hetnet_uav.sim.airspace import Airspace

D_SAFE = 5.0


def _swarm(kind: str, m: int, rng: np.random.Generator) -> np.ndarray:
    """(m, 3) positions [m] of one test family."""
    if kind == "uniform":  # the whole airspace: mostly empty cells
        return rng.uniform(0, [1000, 1000, 300], (m, 3))
    if kind == "corridor":  # the congested corridor, a tenth of the UAVs thrown outside the airspace
        pos = np.c_[rng.uniform(20, 980, m), rng.uniform(480, 520, m), rng.uniform(100, 140, m)]
        out = rng.random(m) < 0.1
        pos[out] *= rng.uniform(-3, 3, (int(out.sum()), 3))
        return pos
    if kind == "lattice":  # integer multiples of 2.5 m: many exactly equal distances
        return rng.integers(0, 6, (m, 3)).astype(float) * 2.5
    if kind == "clusters":  # two tight clusters 5 km apart: the grid between them is empty
        pos = rng.normal(0, 3, (m, 3))
        pos[: m // 2] += 5000.0
        return pos
    if kind == "nonfinite":  # NaN / inf rows never neighbour anyone and have no neighbours
        pos = rng.uniform(0, 100, (m, 3))
        pos[rng.random(m) < 0.1] = np.nan
        pos[rng.random(m) < 0.05, 1] = np.inf
        return pos
    raise ValueError(kind)


KINDS = ("uniform", "corridor", "lattice", "clusters", "nonfinite")


def _brute_knn(pos, k):
    idx, dist = np.empty((pos.shape[0], k), dtype=np.int64), np.empty((pos.shape[0], k))
    k_nearest_kernel(pos, k, idx, dist)
    return idx, dist


def _grid_knn(pos, k):
    idx, dist = np.empty((pos.shape[0], k), dtype=np.int64), np.empty((pos.shape[0], k))
    sk.knn_grid(pos, k, idx, dist)
    return idx, dist


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("m,k", [(1, 4), (2, 4), (5, 8), (60, 4), (333, 4), (200, 1), (150, 0), (97, 7)])
def test_knn_grid_equals_brute_force(kind, m, k):
    rng = np.random.default_rng(m * 10 + k)
    pos = _swarm(kind, m, rng)
    bi, bd = _brute_knn(pos, k)
    gi, gd = _grid_knn(pos, k)
    np.testing.assert_array_equal(gi, bi)
    np.testing.assert_array_equal(gd, bd)
    if kind != "nonfinite":  # the numpy reference (argsort over the distance matrix) agrees too
        ni, nd, _ = nearest_neighbours(pos, k, 50.0)
        np.testing.assert_array_equal(gi, ni)
        np.testing.assert_array_equal(gd, nd)


def _warm_knn(pos, k, prev_pos, prev_idx, prev_dist):
    idx, dist = np.empty((pos.shape[0], k), dtype=np.int64), np.empty((pos.shape[0], k))
    sk.knn_grid_warm(pos, k, idx, dist, prev_pos, prev_idx, prev_dist)
    return idx, dist


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("m,k", [(2, 4), (64, 1), (300, 4), (1000, 4), (400, 7)])
def test_knn_grid_warm_equals_brute_force_whatever_the_previous_lists(kind, m, k):
    """Warm-started from the last step's lists (the env's case), from lists of another
    swarm, from lists that are all wrong (bounds far too small: the fallback), and from
    non-finite previous positions: always the brute-force answer."""
    rng = np.random.default_rng(m + 7 * k)
    prev_pos = _swarm(kind, m, rng)
    prev_idx, prev_dist = _grid_knn(prev_pos, k)
    pos = prev_pos + rng.normal(0.0, 0.3, (m, 3))  # one control step of motion
    jumped = rng.random(m) < 0.05  # respawned since: far from where their lists were found
    pos[jumped] = _swarm(kind, int(jumped.sum()), rng)
    bi, bd = _brute_knn(pos, k)
    other = _swarm(kind, m, rng)
    wrong_idx = rng.integers(-1, m, (m, k))
    nan_prev = prev_pos.copy()
    nan_prev[::3] = np.nan
    for warm in ((prev_pos, prev_idx, prev_dist), (other, *_grid_knn(other, k)),
                 (prev_pos, wrong_idx, np.zeros((m, k))), (nan_prev, prev_idx, prev_dist), (pos, bi, bd)):
        gi, gd = _warm_knn(pos, k, *warm)
        np.testing.assert_array_equal(gi, bi)
        np.testing.assert_array_equal(gd, bd)


def test_knn_grid_ties_go_to_the_lower_index_and_k_beyond_the_swarm_pads():
    # UAV 0 at the origin, 1..4 all at exactly 3 m from it (one per axis direction), 5 at 4 m
    pos = np.array([[0, 0, 0], [0, 3, 0], [3, 0, 0], [0, 0, 3], [-3, 0, 0], [4, 0, 0.0]]) + 100.0
    gi, gd = _grid_knn(pos, 7)
    assert gi[0].tolist() == [1, 2, 3, 4, 5, -1, -1]
    assert gd[0, :5].tolist() == [3.0, 3.0, 3.0, 3.0, 4.0] and np.isinf(gd[0, 5:]).all()
    # 5 is 1 m from 2 and 7 m from 4; 2 and 5 see each other first
    assert gi[5, 0] == 2 and gd[5, 0] == 1.0 and gi[2, 0] == 5
    bi, bd = _brute_knn(pos, 7)
    np.testing.assert_array_equal(gi, bi)
    np.testing.assert_array_equal(gd, bd)


def test_nearest_neighbours_compiled_same_on_both_paths_and_mask_by_range():
    rng = np.random.default_rng(3)
    pos = _swarm("corridor", 400, rng)
    a = nearest_neighbours_compiled(pos, 4, 50.0, grid=True)
    b = nearest_neighbours_compiled(pos, 4, 50.0, grid=False)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert np.array_equal(a[2], a[1] <= 50.0) and a[2].any() and not a[2].all()


def _brute_pairs(pos):
    """Pairs i < j closer than d_safe, written out over all pairs."""
    with np.errstate(invalid="ignore"):  # NaN rows: no pairs
        return [(i, j) for i, j in itertools.combinations(range(pos.shape[0]), 2)
                if np.sqrt(((pos[i] - pos[j]) ** 2).sum()) < D_SAFE]


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("m", [1, 2, 70, 250])
def test_separation_grid_equals_brute_force(kind, m):
    rng = np.random.default_rng(m)
    pos = _swarm(kind, m, rng)
    if kind in ("uniform", "corridor"):
        pos = pos * 0.05  # crowd them so that there are pairs
    f_b, f_g = np.zeros((m, 7), bool), np.zeros((m, 7), bool)
    p_b, p_g = np.zeros((m * m, 2), np.int64), np.zeros((m * m, 2), np.int64)
    n_b = sk.separation_brute(pos, D_SAFE, f_b, p_b)
    n_g = sk.separation_grid(pos, D_SAFE, f_g, p_g)
    assert n_g == n_b
    np.testing.assert_array_equal(p_g[:n_g], p_b[:n_b])  # same pairs in the same order
    np.testing.assert_array_equal(f_g[:, 0], f_b[:, 0])
    if m <= 70:
        assert [tuple(p) for p in p_g[:n_g].tolist()] == _brute_pairs(pos)
    if kind == "lattice" and m > 2:
        assert n_g > 0  # 2.5 m lattice neighbours are pairs, exactly 5 m apart are not
        assert all(np.sqrt(((pos[i] - pos[j]) ** 2).sum()) < D_SAFE for i, j in p_g[:n_g])


def test_separation_grid_reports_every_pair_beyond_the_buffer():
    rng = np.random.default_rng(0)
    pos = rng.uniform(0, 2.0, (100, 3))  # all within 3.5 m: 4950 pairs
    flags, pairs = np.zeros((100, 7), bool), np.zeros((10, 2), np.int64)
    assert sk.separation_grid(pos, D_SAFE, flags, pairs) == 4950
    assert pairs.tolist() == [[0, j] for j in range(1, 11)]
    assert sk.separation_brute(pos, D_SAFE, flags, pairs) == 4950


def test_swarm_grows_its_pair_buffer():
    from hetnet_uav.sim.swarm import QuadSwarm

    cfg = compose(["scenario.num_uavs=200"])
    sw = QuadSwarm(cfg.physics, cfg.scenario, seed=0)
    assert sw._pairs.shape[0] == 8192 < 200 * 199 // 2
    rng = np.random.default_rng(1)
    pos = np.array([500.0, 500.0, 120.0]) + rng.uniform(0, 2.0, (200, 3))  # every pair violates
    sw.set_state(np.arange(200), pos)
    st = sw.events()
    assert st.separation_pairs.shape == (19900, 2) and st.separation.all()
    assert st.separation_pairs.tolist() == [list(p) for p in itertools.combinations(range(200), 2)]
    st = sw.step(np.zeros(200, dtype=np.int64))  # the fused step keeps the grown buffer
    assert st.separation_pairs.shape[0] == len(_brute_pairs(np.asarray(sw.pos_m)))
    sw.close()


@pytest.mark.parametrize("n,na", [(1, 0), (40, 0), (300, 500), (900, 50), (10, 2000)])
def test_spaced_grid_equals_dense(n, na):
    sp = Airspace(compose([]).scenario)
    rng = np.random.default_rng(n + na)
    box = np.array([100.0, 30.0, 30.0])
    pts, avoid = rng.uniform(0, box, (n, 3)), rng.uniform(0, box, (na, 3))
    avoid[: na // 10] += 1000.0  # some far outside the points' grid
    ok = np.empty(n, dtype=bool)
    sk.spaced_grid(pts, avoid, D_SAFE, ok)
    np.testing.assert_array_equal(ok, sp._spaced_dense(pts, avoid))
    assert ok[0] == (na == 0 or bool((np.linalg.norm(avoid - pts[0], axis=1) >= D_SAFE).all()))


def test_mission_sampling_same_missions_on_the_grid_path(monkeypatch):
    import hetnet_uav.sim.airspace as airspace

    sp = Airspace(compose([]).scenario)
    monkeypatch.setattr(airspace, "_DENSE_MAX_PAIRS", 10**12)
    dense = sp.sample_missions(np.random.default_rng(5), 400)
    monkeypatch.setattr(airspace, "_DENSE_MAX_PAIRS", 0)
    grid = sp.sample_missions(np.random.default_rng(5), 400)
    for a, b in zip(dense, grid):
        np.testing.assert_array_equal(a, b)


def test_large_swarm_spawns_keep_d_safe():
    sp = Airspace(compose(["scenario.num_uavs=3000"]).scenario)
    spawn, target = sp.sample_missions(np.random.default_rng(0), 3000)
    for pts in (spawn, target):
        flags, pairs = np.zeros((3000, 7), bool), np.zeros((16, 2), np.int64)
        assert sk.separation_grid(pts, D_SAFE, flags, pairs) == 0


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("m,k,n_moved", [(3, 4, 1), (80, 4, 1), (300, 4, 5), (200, 6, 30), (60, 1, 60), (1000, 4, 17)])
def test_knn_update_after_moves_equals_a_new_search(kind, m, k, n_moved):
    rng = np.random.default_rng(m + n_moved)
    pos = _swarm(kind, m, rng)
    idx, dist = _grid_knn(pos, k)
    moved = rng.choice(m, size=n_moved, replace=False)
    new = _swarm(kind, m, rng)[:n_moved]
    new[: n_moved // 2] = pos[(moved[: n_moved // 2] + 1) % m]  # onto another UAV: distance 0, a tie
    pos[moved] = new
    sk.knn_update(pos, moved.astype(np.int64), idx, dist)
    bi, bd = _brute_knn(pos, k)
    np.testing.assert_array_equal(idx, bi)
    np.testing.assert_array_equal(dist, bd)


def test_env_observations_with_respawn_updates_equal_fresh_searches():
    """The env's shared, incrementally updated neighbour lists equal a new search every step."""
    from hetnet_uav.env.core import SwarmEnv

    env = SwarmEnv(compose(["scenario.num_uavs=120"]))
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    n_ended = 0
    for _ in range(60):
        obs, _, term, trunc, info = env.step(rng.integers(0, env.n_actions, 120))
        n_ended += int((term | trunc).sum())
        pos = np.asarray(env.swarm.pos_m)
        fresh = nearest_neighbours_compiled(pos, 4, env.obs_builder.range_m, grid=False)
        snap = env.snapshot()
        np.testing.assert_array_equal(snap["neighbour_idx"], fresh[0])
        np.testing.assert_array_equal(snap["neighbour_dist_m"], fresh[1])
    assert n_ended > 0  # the update path ran
    env.close()


@pytest.mark.parametrize("k", [1, 7, 40])
def test_respawn_sampling_same_missions_with_prebuilt_grids(monkeypatch, k):
    """Missions placed among 2,000 flying UAVs: dense checks and per-call cell lists agree."""
    import hetnet_uav.sim.airspace as airspace

    sp = Airspace(compose([]).scenario)
    flying_p, flying_t = sp.sample_missions(np.random.default_rng(1), 2000)
    monkeypatch.setattr(airspace, "_DENSE_MAX_PAIRS", 10**12)
    dense = sp.sample_missions(np.random.default_rng(k), k, flying_p, flying_t)
    monkeypatch.setattr(airspace, "_DENSE_MAX_PAIRS", 0)
    grid = sp.sample_missions(np.random.default_rng(k), k, flying_p, flying_t)
    for a, b in zip(dense, grid):
        np.testing.assert_array_equal(a, b)
    for new, old in zip(grid, (flying_p, flying_t)):
        assert np.linalg.norm(new[:, None] - old[None], axis=2).min() >= D_SAFE


@pytest.mark.parametrize("obstacles", [False, True])
def test_corridor_candidates_compiled_equal_numpy_to_the_bit(obstacles):
    """One compiled pass over the 8 n draws gives the array form's candidates, in order."""
    ov = ["scenario.obstacles=[{min_m:[300,480,0],max_m:[420,520,150]},{min_m:[700,0,90],max_m:[720,1000,130]}]"]
    sp = Airspace(compose(ov if obstacles else []).scenario)
    u = np.random.default_rng(11).random(8 * 5000)
    s_ref, t_ref = sp._corridor_numpy(u, 5000)
    s, t = np.empty((5000, 3)), np.empty((5000, 3))
    cnt = sk.corridor_candidates(u, sp._lo, sp._hi, sp.min_dist_m, sp.max_dist_m, sp.obstacle_min_m,
                                 sp.obstacle_max_m, s, t)
    assert 500 < cnt == s_ref.shape[0] < 5000  # some rejected (walls, obstacles), most kept
    np.testing.assert_array_equal(s[:cnt], s_ref)
    np.testing.assert_array_equal(t[:cnt], t_ref)
    if obstacles:
        assert not sp.in_obstacle(s[:cnt]).any() and not sp.in_obstacle(t[:cnt]).any()


def test_spaced_candidates_equal_the_dense_rule_on_a_lattice():
    """Flying UAVs on a 5 m lattice (exact distances d_safe: ties), candidates on a finer one."""
    sp = Airspace(compose([]).scenario)
    g = np.arange(0.0, 60.0, 5.0)
    flying = np.array(list(itertools.product(g, g[:4], g[:4])))[::3] + [100.0, 480.0, 100.0]
    rng = np.random.default_rng(2)
    pts = flying[rng.choice(len(flying), 40)] + rng.choice([0.0, 2.5, 5.0], (40, 3))
    pts = np.concatenate([pts, rng.uniform([100, 480, 100], [160, 500, 120], (200, 3))])
    placed = pts[:3] + [0.0, 0.0, 5.0]
    ok = np.ones(len(pts), dtype=bool)
    sk.spaced_candidates(pts, placed, *sk.spacing_grid(flying, D_SAFE), D_SAFE, ok)
    dense = sp._spaced_dense(pts, np.concatenate([flying, placed]))
    np.testing.assert_array_equal(ok, dense)
    assert 0 < ok.sum() < len(pts)
    # candidates rejected on entry stay rejected, and still count as earlier candidates
    pre = rng.random(len(pts)) < 0.5
    ok = pre.copy()
    sk.spaced_candidates(pts, placed, *sk.spacing_grid(flying, D_SAFE), D_SAFE, ok)
    np.testing.assert_array_equal(ok, pre & dense)


def test_spaced_candidates_with_many_survivors_use_the_cell_list_and_agree():
    """A sparse avoid set lets most of 3,000 candidates through: the earlier-candidate check
    then runs over a cell list (not O(n^2)) and still gives the dense rule's answer."""
    sp = Airspace(compose([]).scenario)
    rng = np.random.default_rng(4)
    flying = rng.uniform([0, 480, 100], [960, 520, 140], (300, 3))
    pts = rng.uniform([0, 480, 100], [960, 520, 140], (3000, 3))
    placed = pts[:5] + [0.0, 0.0, 3.0]
    ok = np.ones(len(pts), dtype=bool)
    sk.spaced_candidates(pts, placed, *sk.spacing_grid(flying, D_SAFE), D_SAFE, ok)
    np.testing.assert_array_equal(ok, sp._spaced_dense(pts, np.concatenate([flying, placed])))
    assert ok.sum() > sk._SPACED_PAIRWISE_MAX and not ok.all()
