"""Scalarization α · r (C5: α on the simplex, per UAV, settable at any step).

:class:`~hetnet_uav.env.core.SwarmEnv` keeps the per-UAV weights (``weights``,
``set_weights``) and reports ``info["scalar_reward"]``; the SB3 adapter uses it.
:class:`ScalarizedParallelEnv` does the same for the PettingZoo API.
"""

from __future__ import annotations

import numpy as np
from pettingzoo.utils.wrappers import BaseParallelWrapper

from .reward import check_simplex, project_to_simplex, scalarize

__all__ = ["ScalarizedParallelEnv", "check_simplex", "project_to_simplex", "scalarize"]


class ScalarizedParallelEnv(BaseParallelWrapper):
    """PettingZoo Parallel env whose rewards are the scalars α_m · r_vec,m (float).

    The weights are the core env's (``set_weights(agent, alpha)`` or the core's
    ``set_weights``); the vector stays available as ``infos[agent]["reward_vector"]``.
    """

    def __init__(self, env):
        super().__init__(env)

    def set_weights(self, agent: str, alpha) -> None:
        self.env.env.set_weights(np.asarray(alpha, dtype=np.float64), [self.env.slot_of(agent)])

    def step(self, actions):
        core = self.env.env
        alpha = np.array(core.weights, copy=True)
        slots = {a: self.env.slot_of(a) for a in self.env.agents}
        obs, rew, term, trunc, infos = self.env.step(actions)
        scalar = {}
        for a, r in rew.items():
            if a in slots:
                scalar[a] = float(np.dot(alpha[slots[a]], r))
                infos[a]["reward_vector"] = r
            else:
                scalar[a] = 0.0
        return obs, scalar, term, trunc, infos
