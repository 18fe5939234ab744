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

:meth:`FewShotMemory.save` / :meth:`FewShotMemory.load` write and read the closed
experiences (``memory.npz``, part of every checkpoint of a hierarchical run), so that a
resumed run keeps what its edge agents learned; experiences still open are not saved.
"""

from __future__ import annotations

import numpy as np

from .kernels import memory_close_flights_kernel, memory_close_kernel, memory_knn_kernel, memory_open_kernel


def _rows(a: np.ndarray, shape: tuple) -> np.ndarray:
    """``a`` broadcast to ``shape`` (one value for all rows allowed), without the call when it fits."""
    return a if a.shape == shape else np.broadcast_to(a, shape)


class FewShotMemory:
    """Per-UAV ring buffers.

    :param num_uavs: M
    :param capacity: experiences kept per UAV (oldest overwritten)
    :param kin_dim: length of the kinematic state vector
    :param use_numba: open/close through the compiled kernels of :mod:`.kernels` (same result
        as the numpy path, which is kept as the reference and the fallback without numba)
    """

    def __init__(self, num_uavs: int, capacity: int, kin_dim: int = 6, use_numba: bool = True):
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
        self.use_numba = bool(use_numba) and memory_open_kernel is not None
        # flat (M*C, ...) views of the buffers: writing at ``uav * C + slot`` through one index
        # array costs a third of the 2-D ``[uav, slot]`` fancy assignment (ticks touch ~10 buffers)
        self._flat = {
            name: getattr(self, name).reshape(m * c, *getattr(self, name).shape[2:])
            for name in ("kin", "kin_sq", "neighbour_zone", "link_state", "target_state", "weights",
                         "outcome", "success", "valid", "usable")
        }

    def open(
        self,
        idx: np.ndarray,
        kin: np.ndarray,
        neighbour_zone: np.ndarray,
        link_state: np.ndarray,
        target_state: np.ndarray,
    ) -> None:
        """Start experiences for UAVs ``idx`` (k,) (distinct): kinematic state (k, D),
        semantic codes (k,)."""
        idx = np.asarray(idx, dtype=np.int64)
        if idx.size == 0:
            return
        kin = np.asarray(kin, dtype=float)
        kin_sq = np.einsum("kd,kd->k", kin, kin)
        if self.use_numba:  # one compiled call instead of ~12 fancy assignments (same result)
            k = idx.shape[0]
            kin, kin_sq = _rows(kin, (k, self.kin_dim)), _rows(kin_sq, (k,))
            codes = [_rows(np.asarray(c, dtype=np.int8), (k,)) for c in (neighbour_zone, link_state, target_state)]
            memory_open_kernel(
                idx, kin, kin_sq, *codes, self.count, self._open_slot,
                self.kin, self.kin_sq, self.neighbour_zone, self.link_state, self.target_state,
                self.outcome, self.success, self.valid, self.usable,
            )
            return
        slot = self.count[idx] % self.capacity
        at, f = idx * self.capacity + slot, self._flat
        f["kin"][at] = kin
        f["kin_sq"][at] = kin_sq
        f["usable"][at] = False
        f["neighbour_zone"][at] = neighbour_zone
        f["link_state"][at] = link_state
        f["target_state"][at] = target_state
        f["valid"][at] = False
        f["success"][at] = False
        f["outcome"][at] = np.nan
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
        open experience are skipped; ``idx`` distinct."""
        idx = np.asarray(idx, dtype=np.int64)
        if self.use_numba:
            memory_close_kernel(
                idx, np.asarray(outcome, dtype=float), np.asarray(crashed, dtype=bool),
                np.asarray(weights, dtype=float), float(rho_thresh), self._open_slot,
                self.weights, self.outcome, self.success, self.valid, self.usable,
            )
            return
        has = self._open_slot[idx] >= 0
        if not has.any():
            return
        all_open = bool(has.all())  # the usual tick: skip the boolean selections
        if not all_open:
            idx = idx[has]
        slot = self._open_slot[idx]
        at, f = idx * self.capacity + slot, self._flat
        out = np.asarray(outcome, dtype=float)
        w = np.asarray(weights, dtype=float)
        bad = np.asarray(crashed, dtype=bool)
        if not all_open:
            out, w, bad = out[has], w[has], bad[has]
        success = ~bad & (out >= rho_thresh)
        f["outcome"][at] = out
        f["weights"][at] = w
        f["success"][at] = success
        f["valid"][at] = True
        f["usable"][at] = success
        self._open_slot[idx] = -1

    def close_flights(self, idx: np.ndarray, reward_sum: np.ndarray, alpha_sum: np.ndarray, start: np.ndarray,
                      step: int, alpha_now: np.ndarray, crashed: np.ndarray, rho_thresh: float) -> None:
        """:meth:`close` at ``step``, the end of the reflection intervals of UAVs ``idx`` (k,) (a
        tick, or their flights ended), from per-UAV interval sums read at ``idx``: ``reward_sum``
        (M,) the scalarized reward summed over the interval, ``alpha_sum`` (M, 3) α summed over its
        steps since ``start`` (M,); the weights used are their time-average, or ``alpha_now`` (M, 3),
        the α in force, for an interval of no step. ``crashed`` (k,)."""
        idx = np.asarray(idx, dtype=np.int64)
        if self.use_numba:  # one compiled call instead of ~10 small array operations (same numbers)
            memory_close_flights_kernel(
                idx, reward_sum, alpha_sum, start, int(step), np.asarray(alpha_now, dtype=float),
                np.asarray(crashed, dtype=bool), float(rho_thresh), self._open_slot,
                self.weights, self.outcome, self.success, self.valid, self.usable,
            )
            return
        steps = step - np.asarray(start)[idx]
        weights = np.asarray(alpha_sum, dtype=float)[idx] / np.maximum(steps, 1)[:, None]
        empty = steps <= 0
        if empty.any():
            weights[empty] = np.asarray(alpha_now, dtype=float)[idx][empty]
        self.close(idx, np.asarray(reward_sum)[idx], crashed, weights, rho_thresh)

    #: arrays of :meth:`state_dict` (the ring buffers and their write counters)
    STATE_ARRAYS = ("kin", "kin_sq", "neighbour_zone", "link_state", "target_state", "weights", "outcome",
                    "success", "valid", "usable", "count")

    def state_dict(self) -> dict:
        """Copies of the buffers (closed experiences; open ones are dropped: valid=False)."""
        out = {name: getattr(self, name).copy() for name in self.STATE_ARRAYS}
        out["shape"] = np.array([self.num_uavs, self.capacity, self.kin_dim], dtype=np.int64)
        return out

    def load_state_dict(self, state) -> None:
        """Restore :meth:`state_dict`'s arrays in place; raises ``ValueError`` on another shape."""
        shape = [int(v) for v in np.asarray(state["shape"]).tolist()]
        if shape != [self.num_uavs, self.capacity, self.kin_dim]:
            raise ValueError(f"few-shot memory of shape (M, capacity, kin_dim) = {tuple(shape)} cannot be loaded "
                             f"into one of {(self.num_uavs, self.capacity, self.kin_dim)}")
        for name in self.STATE_ARRAYS:
            getattr(self, name)[...] = np.asarray(state[name])  # in place: the flat views stay valid
        self._open_slot[:] = -1

    def save(self, path) -> None:
        """Write :meth:`state_dict` to ``path`` (``.npz``)."""
        with open(path, "wb") as f:
            np.savez(f, **self.state_dict())

    def load(self, path) -> None:
        with np.load(path) as z:
            self.load_state_dict({k: z[k] for k in z.files})

    def abandon_open(self) -> None:
        """Forget the experiences still waiting for their outcome (env reset)."""
        self._open_slot[:] = -1

    def retrieve(self, idx: np.ndarray, kin: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The ``k`` nearest successful experiences of UAVs ``idx`` (R,) to ``kin`` (R, D).

        :return: ``(slots (R, k) int, found (R, k) bool)``; slots are nearest first and
            index this memory's per-UAV buffers (``self.weights[idx[r], slots[r, j]]``). Equal
            distances: the lower slot first on the compiled path (the numpy path leaves their
            order to ``argpartition``); places past the found ones hold arbitrary slots.
        """
        idx = np.asarray(idx, dtype=np.int64)
        r = idx.size
        k = min(int(k), self.capacity)
        if r == 0 or k <= 0:
            return np.zeros((r, 0), dtype=np.int64), np.zeros((r, 0), dtype=bool)
        q = np.asarray(kin, dtype=float)
        if self.use_numba and memory_knn_kernel is not None:  # one pass, no (R, C) distance matrix
            slots, found = np.empty((r, k), dtype=np.int64), np.empty((r, k), dtype=bool)
            memory_knn_kernel(idx, np.ascontiguousarray(q), self.kin, self.kin_sq, self.usable, slots, found)
            return slots, found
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
