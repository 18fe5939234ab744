"""Per-slot epsilon-greedy exploration for VecEnvs whose slots are UAVs.

SB3's ``DQN.predict`` draws one coin for the whole batch, so with M UAV slots either all
UAVs explore at a step or none does. Here every slot draws its own coin with the same
epsilon (SB3's ``exploration_rate`` from its linear schedule).
"""

from __future__ import annotations

import numpy as np


def epsilon_greedy(greedy: np.ndarray, epsilon: float, n_actions: int) -> np.ndarray:
    """Replace each entry of ``greedy`` ``(n,)`` by a uniform action with probability ``epsilon``.

    Uses ``np.random`` (seeded by SB3's ``set_random_seed``).
    """
    greedy = np.asarray(greedy).copy()
    if epsilon <= 0.0 or greedy.ndim == 0:
        if greedy.ndim == 0 and epsilon > 0.0 and np.random.rand() < epsilon:
            return np.array(np.random.randint(n_actions))
        return greedy
    explore = np.random.rand(greedy.shape[0]) < epsilon
    if explore.any():
        greedy[explore] = np.random.randint(n_actions, size=int(explore.sum()))
    return greedy
