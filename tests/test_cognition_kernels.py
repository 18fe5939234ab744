"""The compiled tick-path kernels give the same numbers as the numpy forms they replace."""

import numpy as np
import pytest

from hetnet_uav.cognition.edge_agent import EdgeAgents
from hetnet_uav.cognition.kernels import semantic_codes_kernel
from hetnet_uav.cognition.memory import FewShotMemory
from hetnet_uav.cognition.semantics import SemanticThresholds, discretize
from hetnet_uav.env.neighbours import nearest_neighbours, nearest_neighbours_compiled
from cognition_helpers import cfg_for

needs_numba = pytest.mark.skipif(semantic_codes_kernel is None, reason="numba not installed")


@needs_numba
@pytest.mark.parametrize("m,k", [(1, 3), (2, 1), (5, 4), (30, 3), (30, 0)])
def test_compiled_k_nearest_equals_numpy_and_brute_force(m, k):
    rng = np.random.default_rng(m * 10 + k)
    for _ in range(20):
        pos = rng.uniform(0.0, 1000.0, (m, 3))
        idx, dist, mask = nearest_neighbours_compiled(pos, k, 250.0)
        ref = nearest_neighbours(pos, k, 250.0)
        for got, want in zip((idx, dist, mask), ref):
            assert got.dtype == want.dtype and np.array_equal(got, want)  # bit for bit
        for i in range(m):  # brute force: sort the others by Euclidean distance
            others = sorted((float(np.sqrt(((pos[j] - pos[i]) ** 2).sum())), j) for j in range(m) if j != i)
            want_ids = [j for _, j in others[:k]] + [-1] * max(0, k - len(others))
            assert idx[i].tolist() == want_ids
            np.testing.assert_allclose(dist[i, : len(others[:k])], [d for d, _ in others[:k]], rtol=1e-12)
            assert mask[i].tolist() == [d <= 250.0 for d in dist[i]]


@needs_numba
def test_compiled_semantic_codes_match_discretize_at_the_thresholds():
    cfg = cfg_for(num_uavs=8)
    agents = EdgeAgents(cfg, 8)
    th = agents.th
    ds, wf = th.d_safe_m, th.warning_factor
    # neighbour distances around d_safe and warning_factor * d_safe, one out of range, one NaN
    d = np.array([ds * 0.5, ds, wf * ds, np.nextafter(wf * ds, np.inf), 1e9, np.nan, ds * 2, 0.0])
    ok = np.array([True, True, True, True, False, True, True, True])
    wr = np.array([th.wr_stable_mbps, np.nextafter(th.wr_stable_mbps, 0), 0.0, -1e-9, np.nan, 50.0, -3.0, 1.0])
    tgt = np.array([th.target_near_m, np.nextafter(th.target_near_m, np.inf), th.target_far_m,
                    th.target_far_m + 1, 0.0, np.nan, 1e6, 10.0])
    snap = {
        "pos_m": np.zeros((8, 3)), "target_m": np.zeros((8, 3)), "dist_to_target_m": tgt,
        "neighbour_idx": np.arange(1, 9)[:, None] % 8, "neighbour_dist_m": d[:, None],
        "neighbour_in_range": ok[:, None], "wr_mbps": wr, "serving": np.arange(8) % 3,
    }
    sem = agents.semantic_state(snap)
    in_range = ok & (d <= th.sensing_range_m)
    ids_ref = np.where(in_range, snap["neighbour_idx"][:, 0], -1)
    ref = discretize(np.zeros((8, 3)), tgt, wr, snap["serving"], th, (ids_ref, np.where(in_range, d, np.inf)))
    for f in ("neighbour_id", "neighbour_dist_m", "neighbour_zone", "serving", "wr_mbps", "link_state",
              "target_dist_m", "target_state"):
        got, want = getattr(sem, f), getattr(ref, f)
        assert got.dtype == want.dtype and np.array_equal(got, want, equal_nan=True), f
    # the rules written out: Critical d < d_safe, Warning d <= wf d_safe, Safe beyond / none / NaN
    assert sem.neighbour_zone.tolist() == [2, 1, 1, 0, 0, 0, 1, 2]
    # Stable WR >= 20, Hand-over WR < 0, Degraded otherwise (NaN included)
    assert sem.link_state.tolist() == [0, 1, 1, 2, 1, 0, 2, 1]
    # Near <= target_near_m, Approaching <= target_far_m, Far beyond (NaN: Far)
    assert sem.target_state.tolist() == [2, 1, 1, 0, 2, 0, 0, 2]


@needs_numba
def test_compiled_memory_open_close_equal_numpy():
    rng = np.random.default_rng(3)
    m, cap = 6, 4
    fast, ref = FewShotMemory(m, cap, 6), FewShotMemory(m, cap, 6, use_numba=False)
    assert fast.use_numba and not ref.use_numba
    for t in range(15):  # wraps the ring buffers several times; subsets, scalar codes, NaN, crashes
        idx = np.sort(rng.choice(m, size=int(rng.integers(1, m + 1)), replace=False))
        kin = rng.normal(size=(idx.size, 6))
        codes = (rng.integers(0, 3, idx.size).astype(np.int8), np.int8(t % 3), rng.integers(0, 3, idx.size))
        for mem in (fast, ref):
            mem.open(idx, kin, *codes)
        close = np.sort(rng.choice(m, size=int(rng.integers(1, m + 1)), replace=False))
        out = rng.normal(-5.0, 10.0, close.size)
        out[rng.random(close.size) < 0.2] = np.nan
        crashed = rng.random(close.size) < 0.3
        w = rng.dirichlet(np.ones(3), close.size)
        slot = fast._open_slot[close].copy()
        for mem in (fast, ref):
            mem.close(close, out, crashed, w, -10.0)
        # written out: an open experience closes with success = not crashed and outcome >= rho
        has = slot >= 0
        u, s_ = close[has], slot[has]
        assert fast.valid[u, s_].all()
        assert fast.usable[u, s_].tolist() == [bool(not c and o >= -10.0) for c, o in zip(crashed[has], out[has])]
        np.testing.assert_array_equal(fast.weights[u, s_], w[has])
        for f in ("kin", "kin_sq", "neighbour_zone", "link_state", "target_state", "weights", "outcome",
                  "success", "valid", "usable", "count", "_open_slot"):
            assert np.array_equal(getattr(fast, f), getattr(ref, f), equal_nan=True), (t, f)
    q = rng.normal(size=(m, 6))
    (s_fast, f_fast), (s_ref, f_ref) = fast.retrieve(np.arange(m), q, 3), ref.retrieve(np.arange(m), q, 3)
    assert np.array_equal(f_fast, f_ref) and f_ref.any() and not f_ref.all()
    assert np.array_equal(s_fast[f_fast], s_ref[f_ref])  # past the found ones the slots are arbitrary


def test_compiled_retrieval_equals_numpy_on_a_large_memory():
    """K nearest usable experiences, nearest first, on both paths (distinct distances); subsets of
    UAVs and K >= capacity too."""
    rng = np.random.default_rng(7)
    m, cap = 50, 40
    fast, ref = FewShotMemory(m, cap, 6), FewShotMemory(m, cap, 6, use_numba=False)
    for _ in range(cap + 5):
        kin = rng.normal(size=(m, 6)) * 50.0
        codes = (rng.integers(0, 3, m), rng.integers(0, 3, m), rng.integers(0, 3, m))
        out, crashed, w = rng.normal(0.0, 10.0, m), rng.random(m) < 0.1, rng.dirichlet(np.ones(3), m)
        for mem in (fast, ref):
            mem.open(np.arange(m), kin, *codes)
            mem.close(np.arange(m), out, crashed, w, -10.0)
    for idx, k in ((np.arange(m), 5), (np.array([3, 17, 4, 49]), 5), (np.arange(m), cap + 3), (np.array([0]), 1)):
        q = rng.normal(size=(idx.size, 6)) * 50.0
        (s_fast, f_fast), (s_ref, f_ref) = fast.retrieve(idx, q, k), ref.retrieve(idx, q, k)
        assert s_fast.shape == s_ref.shape == (idx.size, min(k, cap))
        assert np.array_equal(f_fast, f_ref) and f_ref.any()
        assert np.array_equal(s_fast[f_fast], s_ref[f_ref])


@needs_numba
@pytest.mark.parametrize("bad", [None, -0.01, 1.006, np.nan])
def test_compiled_example_codes_equal_numpy(bad):
    """Codes of the retrieved examples (weights in hundredths, halves rounded to even), and
    None as on the numpy path when a found example's weight is outside [0, 1]."""
    m = 50
    agents = EdgeAgents(cfg_for(num_uavs=m), m)
    mem = agents.memory
    rng = np.random.default_rng(7)
    mem.weights[...] = rng.integers(0, 401, mem.weights.shape) / 400.0  # many halves of a hundredth
    mem.weights[0, :2] = [[0.0, 0.0, 1.0], [0.005, 0.015, 0.98]]
    mem.neighbour_zone[...] = rng.integers(0, 3, mem.neighbour_zone.shape)
    mem.link_state[...] = rng.integers(0, 3, mem.link_state.shape)
    idx = rng.permutation(m)[:40]
    slots = rng.integers(0, mem.capacity, (40, 3))
    found = rng.random((40, 3)) < 0.7
    found[idx == 0] = True
    slots[idx == 0, :2] = [0, 1]
    if bad is not None:
        r = int(np.flatnonzero(found[:, 1])[3])
        mem.weights[idx[r], slots[r, 1], 2] = bad
        mem.weights[idx[r + 1], slots[r + 1], :] = bad  # not found there: ignored
        found[r + 1] = False
    compiled = agents._example_codes(idx, slots, found)
    mem.use_numba = False
    reference = agents._example_codes(idx, slots, found)
    if bad is None:
        assert compiled.dtype == reference.dtype == np.int64 and np.array_equal(compiled, reference)
        assert (compiled[~found] == -1).all() and (compiled[found] >= 0).all()
    else:
        assert compiled is None and reference is None


@needs_numba
def test_compiled_stale_hits_equal_a_binary_search_by_hand():
    """stale_hits: each id found open and not yet stale is marked once, positions ascending;
    absent ids (below, between, past the callers) and closed or stale calls are skipped."""
    from hetnet_uav.cognition.kernels import stale_hits_kernel

    callers = np.array([2, 3, 7, 11, 12, 40], dtype=np.int64)
    open_ = np.array([True, True, False, True, True, True])
    stale = np.array([False, False, False, True, False, False])
    ids = np.array([-1, 0, 2, 7, 8, 11, 12, 41], dtype=np.int64)
    out = np.empty(ids.size, dtype=np.int64)
    n = stale_hits_kernel(callers, open_, stale, ids, out)
    # by hand: 2 -> position 0 (open); 7 closed; 11 already stale; 12 -> position 4
    assert out[:n].tolist() == [0, 4]
    assert stale.tolist() == [True, False, False, True, True, False]
    assert stale_hits_kernel(callers, open_, stale, ids, out) == 0  # marked once
    rng = np.random.default_rng(4)
    for _ in range(50):
        callers = np.unique(rng.integers(0, 60, 25))
        open_, stale = rng.random(callers.size) < 0.8, rng.random(callers.size) < 0.2
        ids = np.unique(rng.integers(-3, 65, 12))
        pos = {c: i for i, c in enumerate(callers.tolist())}
        want = [pos[c] for c in ids.tolist() if c in pos and open_[pos[c]] and not stale[pos[c]]]
        want_stale = stale.copy()
        want_stale[want] = True
        out = np.empty(ids.size, dtype=np.int64)
        n = stale_hits_kernel(callers, open_, stale, ids, out)
        assert out[:n].tolist() == want and np.array_equal(stale, want_stale)


def memory_numba_available() -> bool:
    from hetnet_uav.cognition.kernels import memory_close_flights_kernel

    return memory_close_flights_kernel is not None


def test_close_flights_stores_the_time_averaged_alpha_and_the_outcome():
    """Three UAVs end their interval: UAV 0 after 4 steps (α summed to (2, 1, 1): mean (0.5, 0.25,
    0.25)), UAV 1 after 0 steps (the α in force), UAV 2 crashed; UAV 3 has no open experience."""
    from hetnet_uav.cognition.memory import FewShotMemory

    for numba in (False, True):
        mem = FewShotMemory(4, 3, kin_dim=2, use_numba=numba)
        assert mem.use_numba == (numba and memory_numba_available())
        mem.open(np.arange(3), np.ones((3, 2)), np.zeros(3), np.zeros(3), np.zeros(3))
        alpha_now = np.array([[0.9, 0.05, 0.05], [0.2, 0.1, 0.7], [0.3, 0.3, 0.4], [1.0, 0.0, 0.0]])
        sums = np.array([[-5.0, 2.0, 1.0, 1.0], [-20.0, 0.0, 0.0, 0.0], [0.0, 0.6, 0.6, 0.8],
                         [1.0, 9.0, 9.0, 9.0]])
        # the wrapper's layout: reward and α sums as strided columns of one array; intervals since
        # steps 6, 10, 8, 3 closed at step 10 (4, 0, 2, 7 steps); UAVs in the order 2, 0, 1, 3
        order = np.array([2, 0, 1, 3])
        mem.close_flights(order, sums[:, 0], sums[:, 1:], np.array([6, 10, 8, 3]), 10, alpha_now,
                          np.array([True, False, False, False]), -10.0)
        np.testing.assert_allclose(mem.weights[:3, 0], [[0.5, 0.25, 0.25], [0.2, 0.1, 0.7], [0.3, 0.3, 0.4]])
        np.testing.assert_allclose(mem.outcome[:3, 0], [-5.0, -20.0, 0.0])
        assert mem.valid[:, 0].tolist() == [True, True, True, False]
        assert mem.usable[:, 0].tolist() == [True, False, False, False]  # -20 < rho; UAV 2 crashed
        assert not mem.valid[3].any() and mem.num_successful().tolist() == [1, 0, 0, 0]
