"""env.neighbours.NeighbourCache: one search per state, the reference's lists after any change."""

from __future__ import annotations

import numpy as np
import pytest

from hetnet_uav.env import neighbours
from hetnet_uav.env.neighbours import NeighbourCache, nearest_neighbours


def _corridor(m: int, rng: np.random.Generator) -> np.ndarray:
    return np.c_[rng.uniform(20, 980, m), rng.uniform(480, 520, m), rng.uniform(100, 140, m)]


@pytest.mark.parametrize("m", [30, 400])  # brute force and grid paths
def test_cache_follows_moves_respawns_and_unchanged_states(m, monkeypatch):
    if neighbours.knn_update is None:
        pytest.skip("numba absent: no update path")
    updates, real = [], neighbours.knn_update
    monkeypatch.setattr(neighbours, "knn_update", lambda *a: (updates.append(1), real(*a)))
    rng = np.random.default_rng(m)
    cache = NeighbourCache(4, 50.0)
    pos = _corridor(m, rng)
    first = cache.search(pos)
    assert cache.search(pos.copy()) is first  # the same state: no new search
    for step in range(5):
        pos = pos + rng.normal(0.0, 0.6, pos.shape)  # everyone flies (warm-started search)
        got = cache.search(pos)
        for a, b in zip(got, nearest_neighbours(pos, 4, 50.0)):
            np.testing.assert_array_equal(a, b)
        moved = rng.choice(m, size=max(1, m // 40), replace=False)  # respawns: only these jump
        pos = pos.copy()
        pos[moved] = _corridor(moved.size, rng)
        got = cache.search(pos, moved=moved)
        for a, b in zip(got, nearest_neighbours(pos, 4, 50.0)):
            np.testing.assert_array_equal(a, b)
    assert len(updates) == 5  # every respawn step took the O(M)-per-row update, not a new search


def test_moved_hint_that_is_wrong_falls_back_to_a_full_search():
    rng = np.random.default_rng(3)
    cache = NeighbourCache(3, 50.0)
    pos = _corridor(200, rng)
    cache.search(pos)
    pos = pos + 1.0  # every row moved, but the hint names only row 0
    got = cache.search(pos, moved=np.array([0]))
    for a, b in zip(got, nearest_neighbours(pos, 3, 50.0)):
        np.testing.assert_array_equal(a, b)
