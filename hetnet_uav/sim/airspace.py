"""The airspace ``[0, X] x [0, Y] x [0, Z]`` (m): missions, separation, boundary events.

Mission layouts (``scenario.mission_layout``):

- ``corridor``: an east-west aerial highway through the airspace centre, lateral width
  ``corridor_width_m`` (y in ``Y/2 +- w/2``), altitudes in ``[min_altitude_m,
  max_altitude_m]``. A UAV spawns anywhere in it and its target lies along the corridor,
  east or west of the spawn (lateral and altitude offsets inside the corridor too).
- ``uniform``: spawn uniform in the altitude band; target in a uniformly random direction.

In both, ``|target - spawn|`` is in ``[min_mission_distance_m, max_mission_distance_m]``,
points keep ``edge_margin_m`` from the lateral walls, spawns keep ``d_safe`` from each
other and from ``avoid_pos_m`` (UAVs already flying), targets keep ``d_safe`` from each
other and from ``avoid_target_m`` (unique targets), and no point lies inside an obstacle.
Sampling is vectorized rejection in rounds (no per-UAV loop), each round sized by the
acceptance of the earlier ones. The compiled form of the
event checks used by QuadSwarm is :func:`hetnet_uav.sim.kernels.events_kernel`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

try:
    from .kernels import corridor_candidates as _corridor_candidates
except ImportError:  # pragma: no cover - numba missing
    _corridor_candidates = None

_MAX_ROUNDS = 200
_MAX_STALLED_ROUNDS = 10  # rounds in a row that place nothing: give up
_MAX_ROUND_CANDIDATES = 20_000  # per round (memory of the spacing check stays small)
_DENSE_MAX_PAIRS = 256  # above this many candidate pairs the spacing check uses cell lists


def _round_size(need: int, asked: int, accepted: int) -> int:
    """Candidates to draw for ``need`` more missions: ``4 need + 8`` in the first round (what
    one round fills in a sparse airspace), then sized by the acceptance seen so far, so that a
    crowded corridor (a few % accepted at M = 3000) fills in about two rounds, not seven."""
    base = 4 * need + 8
    if asked == 0:
        return base
    rate = max(accepted / asked, 1.0 / 64.0)  # floor: a stalled round does not ask for millions
    return max(base, min(int(1.5 * need / rate) + 8, _MAX_ROUND_CANDIDATES))


class Airspace:
    """Geometry of one scenario.

    :param scenario_cfg: the ``scenario`` config node
    """

    def __init__(self, scenario_cfg: Any):
        self.size_m = np.asarray(list(scenario_cfg.airspace_size_m), dtype=float)  # (3,) X, Y, Z
        self.d_safe_m = float(scenario_cfg.d_safe_m)
        self.layout = str(scenario_cfg.mission_layout)
        self.min_alt_m = float(scenario_cfg.min_altitude_m)
        self.max_alt_m = float(scenario_cfg.max_altitude_m)
        self.min_dist_m = float(scenario_cfg.min_mission_distance_m)
        self.max_dist_m = float(scenario_cfg.max_mission_distance_m)
        self.corridor_width_m = float(scenario_cfg.corridor_width_m)
        self.edge_margin_m = float(scenario_cfg.edge_margin_m)
        obs = list(scenario_cfg.obstacles)
        self.obstacle_min_m = np.array([list(o.min_m) for o in obs], dtype=float).reshape(-1, 3)
        self.obstacle_max_m = np.array([list(o.max_m) for o in obs], dtype=float).reshape(-1, 3)
        for i, (lo, hi) in enumerate(zip(self.obstacle_min_m, self.obstacle_max_m)):
            if np.any(hi <= lo):
                raise ValueError(f"scenario.obstacles[{i}]: max_m {hi.tolist()} must exceed min_m {lo.tolist()}")
        x, y, _ = self.size_m
        m = self.edge_margin_m
        if self.layout == "corridor":
            yc, w = 0.5 * y, self.corridor_width_m
            self._lo = np.array([m, max(m, yc - 0.5 * w), self.min_alt_m])
            self._hi = np.array([x - m, min(y - m, yc + 0.5 * w), self.max_alt_m])
        else:
            self._lo = np.array([m, m, self.min_alt_m])
            self._hi = np.array([x - m, y - m, self.max_alt_m])
        if np.any(self._hi <= self._lo):
            raise ValueError(f"scenario: mission region {self._lo.tolist()}..{self._hi.tolist()} is empty "
                             "(check airspace_size_m, edge_margin_m, corridor_width_m, altitudes)")
        if self.min_dist_m > float(np.linalg.norm(self._hi - self._lo)):
            raise ValueError(f"scenario.min_mission_distance_m={self.min_dist_m} exceeds the mission region's "
                             f"diagonal {np.linalg.norm(self._hi - self._lo):.1f} m")

    # ---- geometry -------------------------------------------------------------------------
    @staticmethod
    def pairwise_distance_m(pos_m: np.ndarray) -> np.ndarray:
        """Euclidean distances ``(M,M)`` (m) of positions ``(M,3)`` (exact differences)."""
        diff = pos_m[:, None, :] - pos_m[None, :, :]
        return np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))

    def separation(self, pos_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """All pairs with ``||x_m - x_j|| < d_safe``.

        :return: ``violating (M,) bool`` and ``pairs (P,2) int`` with ``i < j``
        """
        d = self.pairwise_distance_m(pos_m)
        close = d < self.d_safe_m
        np.fill_diagonal(close, False)
        i, j = np.nonzero(np.triu(close, 1))
        return close.any(axis=1), np.stack([i, j], axis=1).astype(np.int64)

    def out_of_bounds(self, pos_m: np.ndarray) -> np.ndarray:
        """``(M,) bool``: outside ``[0,X] x [0,Y] x (-inf, Z]`` (below ground is ``ground``)."""
        return ((pos_m[:, 0] < 0.0) | (pos_m[:, 0] > self.size_m[0]) | (pos_m[:, 1] < 0.0)
                | (pos_m[:, 1] > self.size_m[1]) | (pos_m[:, 2] > self.size_m[2]))

    @staticmethod
    def ground(pos_m: np.ndarray) -> np.ndarray:
        """``(M,) bool``: at or below the ground, ``z <= 0``."""
        return pos_m[:, 2] <= 0.0

    def in_obstacle(self, pos_m: np.ndarray) -> np.ndarray:
        """``(M,) bool``: inside any axis-aligned obstacle box (faces included)."""
        if self.obstacle_min_m.shape[0] == 0:
            return np.zeros(pos_m.shape[0], dtype=bool)
        p = pos_m[:, None, :]
        inside = (p >= self.obstacle_min_m[None]) & (p <= self.obstacle_max_m[None])
        return inside.all(axis=2).any(axis=1)

    # ---- missions -------------------------------------------------------------------------
    def _candidates(self, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``n`` spawn/target candidates satisfying region and distance (not spacing) rules."""
        lo, hi = self._lo, self._hi
        if self.layout == "corridor":
            # the 8 n draws of the four calls the numpy form makes, in one call (the same stream);
            # one compiled pass instead of ~20 array operations per round
            u = rng.random(8 * n)
            if _corridor_candidates is None:
                return self._corridor_numpy(u, n)
            spawn, target = np.empty((n, 3)), np.empty((n, 3))
            cnt = _corridor_candidates(u, lo, hi, self.min_dist_m, self.max_dist_m, self.obstacle_min_m,
                                       self.obstacle_max_m, spawn, target)
            return spawn[:cnt], target[:cnt]
        # lo + (hi - lo) u is what Generator.uniform(lo, hi) computes, draw for draw (same
        # numbers), without its per-call broadcasting cost
        spawn = lo + (hi - lo) * rng.random((n, 3))
        d = rng.normal(size=(n, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        target = spawn + d * rng.uniform(self.min_dist_m, self.max_dist_m, size=n)[:, None]
        return self._accepted(spawn, target)

    def _corridor_numpy(self, u: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Corridor candidates from the draws ``u (8 n,)`` by array operations: the reference of
        :func:`~hetnet_uav.sim.kernels.corridor_candidates` (same numbers to the bit)."""
        lo, hi = self._lo, self._hi
        spawn = lo + (hi - lo) * u[:3 * n].reshape(n, 3)
        target = lo + (hi - lo) * u[3 * n:6 * n].reshape(n, 3)
        lateral = np.sqrt((target[:, 1] - spawn[:, 1]) ** 2 + (target[:, 2] - spawn[:, 2]) ** 2)
        dist = self.min_dist_m + (self.max_dist_m - self.min_dist_m) * u[6 * n:7 * n]  # Generator.uniform's form
        dx = np.sqrt(np.maximum(dist**2 - lateral**2, 0.0))
        east = u[7 * n:] < 0.5
        target[:, 0] = spawn[:, 0] + np.where(east, dx, -dx)
        return self._accepted(spawn, target)

    def _accepted(self, spawn: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The candidate pairs that satisfy the region, distance and obstacle rules, in order."""
        lo, hi = self._lo, self._hi
        dist = np.linalg.norm(target - spawn, axis=1)
        ok = ((target >= lo).all(1) & (target <= hi).all(1)
              & (dist >= self.min_dist_m) & (dist <= self.max_dist_m)
              & ~self.in_obstacle(spawn) & ~self.in_obstacle(target))
        return spawn[ok], target[ok]

    def _spaced(self, pts: np.ndarray, avoid: np.ndarray) -> np.ndarray:
        """``(n,) bool``: keeps ``d_safe`` from ``avoid`` and from every earlier point of ``pts``.

        Over cell lists (:func:`~hetnet_uav.sim.kernels.spaced_grid`) once the (n + len(avoid))
        x n distance matrices would be large; same result as :meth:`_spaced_dense`."""
        if pts.shape[0] * (pts.shape[0] + avoid.shape[0]) > _DENSE_MAX_PAIRS:
            from .kernels import spaced_grid

            ok = np.empty(pts.shape[0], dtype=bool)
            spaced_grid(np.ascontiguousarray(pts, dtype=np.float64), np.ascontiguousarray(avoid, dtype=np.float64),
                        self.d_safe_m, ok)
            return ok
        return self._spaced_dense(pts, avoid)

    def _avoid_grid(self, avoid: np.ndarray, k: int):
        """Cell list of ``avoid`` for :meth:`_spaced_split` when the dense check would be large
        (None: check densely; also for a non-finite row, which the dense rule handles)."""
        if avoid.shape[0] * (4 * k + 8) <= _DENSE_MAX_PAIRS or not np.isfinite(avoid).all():
            return None
        from .kernels import spacing_grid

        return spacing_grid(np.ascontiguousarray(avoid, dtype=np.float64), self.d_safe_m)

    def _spaced_split(self, pts: np.ndarray, avoid: np.ndarray, grid, placed: np.ndarray,
                      ok: np.ndarray | None = None) -> np.ndarray:
        """``ok & _spaced(pts, avoid ∪ placed)`` with ``avoid``'s cell list ``grid`` prebuilt (or
        None); the cell-list path checks only the candidates ``ok (n,) bool`` still admits."""
        if grid is None:
            spaced = self._spaced(pts, np.concatenate([avoid, placed]))
            return spaced if ok is None else ok & spaced
        from .kernels import spaced_candidates

        ok = np.ones(pts.shape[0], dtype=bool) if ok is None else ok.copy()
        spaced_candidates(np.ascontiguousarray(pts, dtype=np.float64), np.ascontiguousarray(placed, dtype=np.float64),
                          *grid, self.d_safe_m, ok)
        return ok

    def _spaced_dense(self, pts: np.ndarray, avoid: np.ndarray) -> np.ndarray:
        """:meth:`_spaced` by dense distance matrices (the reference; faster for few points)."""
        ok = np.ones(pts.shape[0], dtype=bool)
        if avoid.shape[0]:
            da = np.linalg.norm(pts[:, None, :] - avoid[None, :, :], axis=2)
            ok &= (da >= self.d_safe_m).all(axis=1)
        dp = self.pairwise_distance_m(pts)
        ok &= ~np.tril(dp < self.d_safe_m, -1).any(axis=1)
        return ok

    def sample_missions(self, rng: np.random.Generator, k: int, avoid_pos_m: np.ndarray | None = None,
                        avoid_target_m: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``k`` new missions: ``spawn (k,3)``, ``target (k,3)`` (m); rules in the module doc.

        Raises ``RuntimeError`` if the airspace is too crowded to place them.
        """
        avoid_p = np.zeros((0, 3)) if avoid_pos_m is None else np.asarray(avoid_pos_m, float).reshape(-1, 3)
        avoid_t = np.zeros((0, 3)) if avoid_target_m is None else np.asarray(avoid_target_m, float).reshape(-1, 3)
        spawns, targets = np.zeros((0, 3)), np.zeros((0, 3))
        # many UAVs already flying: their cell lists are built once per call, not once per round
        grid_p, grid_t = self._avoid_grid(avoid_p, k), self._avoid_grid(avoid_t, k)
        stalled, asked, accepted = 0, 0, 0
        for _ in range(_MAX_ROUNDS):
            need = k - spawns.shape[0]
            if need <= 0 or stalled >= _MAX_STALLED_ROUNDS:
                break
            n = _round_size(need, asked, accepted)
            s, t = self._candidates(rng, n)
            # a target is checked only where its spawn passed (same answer, half the work)
            ok_spawn = self._spaced_split(s, avoid_p, grid_p, spawns)
            ok = self._spaced_split(t, avoid_t, grid_t, targets, ok_spawn)
            asked, accepted = asked + n, accepted + int(ok.sum())
            # survivors are spaced from every earlier candidate, hence from each other; a
            # candidate rejected only because of an earlier rejected one is retried next round
            stalled = 0 if ok.any() else stalled + 1
            spawns = np.concatenate([spawns, s[ok][:need]])
            targets = np.concatenate([targets, t[ok][:need]])
        if spawns.shape[0] < k:
            raise RuntimeError(f"could not place {k} missions with d_safe={self.d_safe_m} m spacing in the "
                               f"{self.layout} layout (placed {spawns.shape[0]}); the airspace is too crowded "
                               "(a wider scenario.corridor_width_m or scenario=sparse holds more)")
        return spawns, targets

