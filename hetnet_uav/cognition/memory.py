"""Few-shot memory D^m of every edge agent (paper Sec. IV-D), as ring buffers over UAVs.

An experience is (kinematic state, semantic state, weights used, outcome over the
following reflection interval). It is written in two halves: :meth:`FewShotMemory.open`
at a reflection tick (kinematic and semantic state), :meth:`FewShotMemory.close` at the
next tick or when the flight ends (weights used = the time-average of α over the interval,
since an answer lands t_edge into it; outcome = the UAV's scalarized reward summed over the
interval; whether it crashed). An experience is *successful* when the UAV did not crash
during the interval and its outcome is at least rho_thresh (it would not have triggered a
reflection itself).

Retrieval: the K successful experiences nearest in Euclidean distance to the current
kinematic state, nearest first. All operations are vectorized over UAVs.
"""

from __future__ import annotations

import numpy as np


class FewShotMemory:
    """Per-UAV ring buffers.

    :param num_uavs: M
    :param capacity: experiences kept per UAV (oldest overwritten)
    :param kin_dim: length of the kinematic state vector
    """

    def __init__(self, num_uavs: int, capacity: int, kin_dim: int = 6):
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.num_uavs, self.capacity, self.kin_dim = int(num_uavs), int(capacity), int(kin_dim)
        m, c = self.num_uavs, self.capacity
        self.kin = np.zeros((m, c, kin_dim))
        self.kin_sq = np.zeros((m, c))  # |kin|^2, for distances by one batched matmul
        self.neighbour_zone = np.zeros((m, c), dtype=np.int8)
        self.link_state = np.zeros((m, c), dtype=np.int8)
        self.target_state = np.zeros((m, c), dtype=np.int8)
        self.weights = np.zeros((m, c, 3))
        self.outcome = np.full((m, c), np.nan)
        self.success = np.zeros((m, c), dtype=bool)
        self.valid = np.zeros((m, c), dtype=bool)  # closed experiences
        self.usable = np.zeros((m, c), dtype=bool)  # valid & success: retrievable
        self.count = np.zeros(m, dtype=np.int64)  # experiences ever opened
        self._open_slot = np.full(m, -1, dtype=np.int64)  # slot awaiting its outcome

    def open(
        self,
        idx: np.ndarray,
        kin: np.ndarray,
        neighbour_zone: np.ndarray,
        link_state: np.ndarray,
        target_state: np.ndarray,
    ) -> None:
        """Start experiences for UAVs ``idx`` (k,): kinematic state (k, D), semantic codes (k,)."""
        idx = np.asarray(idx, dtype=np.int64)
        if idx.size == 0:
            return
        slot = self.count[idx] % self.capacity
        kin = np.asarray(kin, dtype=float)
        self.kin[idx, slot] = kin
        self.kin_sq[idx, slot] = np.einsum("kd,kd->k", kin, kin)
        self.usable[idx, slot] = False
        self.neighbour_zone[idx, slot] = neighbour_zone
        self.link_state[idx, slot] = link_state
        self.target_state[idx, slot] = target_state
        self.valid[idx, slot] = False
        self.success[idx, slot] = False
        self.outcome[idx, slot] = np.nan
        self._open_slot[idx] = slot
        self.count[idx] += 1

    def close(
        self,
        idx: np.ndarray,
        outcome: np.ndarray,
        crashed: np.ndarray,
        weights: np.ndarray,
        rho_thresh: float,
    ) -> None:
        """Finish the open experiences of UAVs ``idx`` (k,): ``outcome`` (k,) interval reward,
        ``crashed`` (k,) crash during the interval, ``weights`` (k, 3) α used. UAVs without an
        open experience are skipped."""
        idx = np.asarray(idx, dtype=np.int64)
        has = self._open_slot[idx] >= 0
        if not has.any():
            return
        idx = idx[has]
        slot = self._open_slot[idx]
        out = np.asarray(outcome, dtype=float)[has]
        self.outcome[idx, slot] = out
        self.weights[idx, slot] = np.asarray(weights, dtype=float)[has]
        self.success[idx, slot] = (~np.asarray(crashed, dtype=bool)[has]) & (out >= rho_thresh)
        self.valid[idx, slot] = True
        self.usable[idx, slot] = self.success[idx, slot]
        self._open_slot[idx] = -1

    def abandon_open(self) -> None:
        """Forget the experiences still waiting for their outcome (env reset)."""
        self._open_slot[:] = -1

    def retrieve(self, idx: np.ndarray, kin: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The ``k`` nearest successful experiences of UAVs ``idx`` (R,) to ``kin`` (R, D).

        :return: ``(slots (R, k) int, found (R, k) bool)``; slots are nearest first and
            index this memory's per-UAV buffers (``self.weights[idx[r], slots[r, j]]``).
        """
        idx = np.asarray(idx, dtype=np.int64)
        r = idx.size
        k = min(int(k), self.capacity)
        if r == 0 or k <= 0:
            return np.zeros((r, 0), dtype=np.int64), np.zeros((r, 0), dtype=bool)
        q = np.asarray(kin, dtype=float)
        full = r == self.num_uavs and bool((idx == np.arange(r)).all())
        kin_m, kin_sq, usable = (
            (self.kin, self.kin_sq, self.usable)
            if full
            else (self.kin[idx], self.kin_sq[idx], self.usable[idx])
        )
        # |a - q|^2 = |a|^2 - 2 a.q + |q|^2 (one batched matmul instead of an (R, C, D) difference)
        dist = kin_sq - 2.0 * np.matmul(kin_m, q[:, :, None])[:, :, 0] + np.einsum("rd,rd->r", q, q)[:, None]
        dist[~usable] = np.inf
        rows = np.arange(r)[:, None]
        if k < self.capacity:
            part = np.argpartition(dist, k - 1, axis=1)[:, :k]
        else:
            part = np.broadcast_to(np.arange(self.capacity), (r, self.capacity))
        part_d = dist[rows, part]
        order = np.argsort(part_d, axis=1, kind="stable")
        slots = part[rows, order]
        found = np.isfinite(part_d[rows, order])
        return slots, found

    def num_successful(self) -> np.ndarray:
        """(M,) successful experiences stored per UAV."""
        return self.usable.sum(axis=1)
