"""The K-nearest-neighbour search of the environment, in one place.

- :func:`nearest_neighbours`: the numpy reference over the (M, M) distance matrix;
- :func:`nearest_neighbours_compiled`: the dispatch to the compiled kernels, with the same
  result: below ``KNN_GRID_MIN_UAVS`` UAVs by brute force (``env.kernels.k_nearest_kernel``),
  from there on over a uniform grid (``sim.kernels.knn_grid``, or ``knn_grid_warm`` started
  from the last search's lists);
- :class:`NeighbourCache`: the env's policy of one search per state, shared by the proximity
  penalty, the observation and ``snapshot()``; after respawns only the rows the moved UAVs
  touch are redone (``sim.kernels.knn_update``).

Every path gives the reference's lists to the bit: nearest first, ties to the lower index,
padded with ``-1`` / ``inf`` when fewer than K others exist (``tests/test_sim_grid.py``). The
compiled kernels stay in ``sim/kernels.py`` and ``env/kernels.py`` because numba keeps its disk
cache per source file; this module imports them and holds no kernel of its own.
"""

from __future__ import annotations

import numpy as np

from .kernels import k_nearest_kernel

try:
    from hetnet_uav.radio.kernels import rows_equal_except
    from hetnet_uav.sim.kernels import knn_grid, knn_grid_warm, knn_update
except ImportError:  # pragma: no cover - no numba
    knn_grid = knn_grid_warm = knn_update = rows_equal_except = None

KNN_GRID_MIN_UAVS = 48  # from here on the grid search is faster than the O(M^2) loop (bench env)
# respawns of more slots than this in one step: a new grid search is cheaper than the update
# (at M = 3,000 the update of 32 moved slots costs about half a new search)
KNN_UPDATE_MAX_MOVED = 32


def nearest_neighbours(pos_m: np.ndarray, k: int,
                       sensing_range_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The K nearest other UAVs of every UAV, vectorized over the (M, M) distance matrix.

    :param pos_m: (M, 3) positions [m].
    :param k: K, neighbours per UAV.
    :param sensing_range_m: neighbours farther than this are masked out.
    :return: ``idx (M, K)`` int (index of the neighbour, -1 if none), ``dist_m (M, K)``
        (inf if none), ``mask (M, K)`` bool (within range), nearest first (ties: lower index).
    """
    m = pos_m.shape[0]
    kk = min(k, m - 1)
    if kk <= 0 or k <= 0:
        return np.full((m, k), -1, dtype=np.int64), np.full((m, k), np.inf), np.zeros((m, k), dtype=bool)
    diff = pos_m[None, :, :] - pos_m[:, None, :]
    d = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
    d.flat[:: m + 1] = np.inf
    rows = np.arange(m)[:, None]
    # a full stable sort: argpartition would pick an arbitrary index among equal K-th distances
    near = np.argsort(d, axis=1, kind="stable")[:, :kk]
    dist = d[rows, near]
    if kk < k:
        near = np.concatenate([near, np.full((m, k - kk), -1, dtype=near.dtype)], axis=1)
        dist = np.concatenate([dist, np.full((m, k - kk), np.inf)], axis=1)
    return near.astype(np.int64, copy=False), dist, dist <= sensing_range_m


def nearest_neighbours_compiled(pos_m: np.ndarray, k: int, sensing_range_m: float, grid: bool | None = None,
                                prev=None):
    """Compiled twin of :func:`nearest_neighbours` (the same ``(idx, dist_m, mask)``); the numpy
    reference without numba.

    :param grid: search over a uniform grid (True), by brute force (False); None: the grid
        from ``KNN_GRID_MIN_UAVS`` UAVs on.
    :param prev: ``(pos_m (M, 3), idx (M, K), dist_m (M, K))`` of the last search, to start the
        grid search from (``sim.kernels.knn_grid_warm``; the same result).
    """
    if k_nearest_kernel is None:  # pragma: no cover
        return nearest_neighbours(pos_m, k, sensing_range_m)
    pos = np.ascontiguousarray(pos_m, dtype=np.float64)
    m = pos.shape[0]
    idx = np.empty((m, k), dtype=np.int64)
    dist = np.empty((m, k))
    if grid if grid is not None else m >= KNN_GRID_MIN_UAVS:
        if prev is not None and prev[0].shape == pos.shape and prev[1].shape == (m, k) == prev[2].shape:
            prev_pos, prev_idx, prev_dist = (np.ascontiguousarray(a, dtype=t)
                                             for a, t in zip(prev, (np.float64, np.int64, np.float64)))
            knn_grid_warm(pos, int(k), idx, dist, prev_pos, prev_idx, prev_dist)
        else:
            knn_grid(pos, int(k), idx, dist)
    else:
        k_nearest_kernel(pos, int(k), idx, dist)
    return idx, dist, dist <= sensing_range_m


class NeighbourCache:
    """The K nearest neighbours of the current positions, searched once per state.

    :param k: K, neighbours per UAV (the env asks for ``max(K, 1)``: the proximity penalty reads
        the nearest even when the observation has no neighbour group).
    :param sensing_range_m: range of the ``in_range`` mask [m].
    """

    def __init__(self, k: int, sensing_range_m: float):
        self.k = int(k)
        self.range_m = float(sensing_range_m)
        self._pos = self._nb = None  # positions of the last search and its (idx, dist_m, in_range)

    def search(self, pos_m: np.ndarray,
               moved: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(idx (M, K), dist_m (M, K), in_range (M, K))`` of ``pos_m (M, 3)`` [m]; the cached
        lists when the positions did not change.

        :param moved: slots that alone moved since the last search (the respawned ones): a few are
            updated in O(M) each (``knn_update``) instead of a new O(M) grid search; any other
            change is a new search, warm-started from the last lists.
        """
        pos = np.asarray(pos_m, dtype=np.float64)
        m = pos.shape[0]
        if (moved is not None and self._pos is not None and knn_update is not None
                and 0 < moved.size <= min(KNN_UPDATE_MAX_MOVED, m // 16)):
            moved = np.ascontiguousarray(moved, dtype=np.int64)
            skip = np.zeros(m, dtype=bool)
            skip[moved] = True
            if rows_equal_except(pos, self._pos, skip):  # no copies of row selections
                idx, dist = self._nb[0].copy(), self._nb[1].copy()
                knn_update(pos, moved, idx, dist)
                self._nb, self._pos = (idx, dist, dist <= self.range_m), pos.copy()
                return self._nb
        if self._pos is not None and np.array_equal(pos, self._pos):
            return self._nb
        prev = None if self._pos is None else (self._pos, self._nb[0], self._nb[1])  # a warm start
        self._nb = nearest_neighbours_compiled(pos, self.k, self.range_m, prev=prev)
        self._pos = pos.copy()
        return self._nb
