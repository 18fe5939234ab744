"""The hybrid action a_t^m = [a_mot, a_tele] as one ``Discrete(P * N)`` index.

``a = primitive * N + node``: P motion primitives (``sim``) times N = B + 1 serving nodes
(TBS-1 ... TBS-B, HAPS last).
"""

from __future__ import annotations

import numpy as np


class HybridActionCodec:
    """Split and join the flat discrete action.

    :param num_primitives: P, motion primitives of the swarm's controller.
    :param num_nodes: N = B + 1 serving nodes.
    """

    def __init__(self, num_primitives: int, num_nodes: int):
        if num_primitives < 1:
            raise ValueError(f"num_primitives={num_primitives} must be >= 1")
        if num_nodes < 1:
            raise ValueError(f"num_nodes={num_nodes} must be >= 1")
        self.num_primitives = int(num_primitives)
        self.num_nodes = int(num_nodes)
        self.n_actions = self.num_primitives * self.num_nodes

    def check(self, actions: np.ndarray, num_uavs: int) -> np.ndarray:
        """Validate an ``(M,)`` integer action array; returns it as int64."""
        a = np.asarray(actions)
        if a.shape != (num_uavs,):
            a = a.reshape(-1) if a.size == num_uavs else a
            if a.shape != (num_uavs,):
                raise ValueError(f"actions must have shape ({num_uavs},), got {np.shape(actions)}")
        if a.dtype.kind not in "iu":
            if a.dtype.kind == "f" and np.all(np.isfinite(a)) and np.all(a == np.round(a)):
                a = a.astype(np.int64)
            else:
                raise ValueError(f"actions must be integers in [0, {self.n_actions}), got dtype {a.dtype}")
        if a.size and (a.min() < 0 or a.max() >= self.n_actions):
            bad = int(np.flatnonzero((a < 0) | (a >= self.n_actions))[0])
            raise ValueError(
                f"actions[{bad}]={int(a[bad])} is outside [0, {self.n_actions}) "
                f"(= {self.num_primitives} primitives x {self.num_nodes} nodes)"
            )
        return a.astype(np.int64, copy=False)

    def split(self, actions) -> tuple[np.ndarray, np.ndarray]:
        """``a -> (primitive, node)``, element-wise (works on scalars and arrays)."""
        a = np.asarray(actions, dtype=np.int64)
        return a // self.num_nodes, a % self.num_nodes

    def join(self, primitive, node) -> np.ndarray:
        """``(primitive, node) -> a``; raises on out-of-range parts."""
        p = np.asarray(primitive, dtype=np.int64)
        n = np.asarray(node, dtype=np.int64)
        if p.size and (p.min() < 0 or p.max() >= self.num_primitives):
            raise ValueError(f"primitive outside [0, {self.num_primitives})")
        if n.size and (n.min() < 0 or n.max() >= self.num_nodes):
            raise ValueError(f"node outside [0, {self.num_nodes})")
        return p * self.num_nodes + n
