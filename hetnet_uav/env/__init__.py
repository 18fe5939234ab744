"""The H-MO-POMDP environment: composes ``sim`` (the swarm) and ``radio`` (the ITNTN).

- :class:`~hetnet_uav.env.core.SwarmEnv` -- vectorized core (arrays over M UAVs).
- :class:`~hetnet_uav.env.parallel.HMOPOMDPParallelEnv` -- PettingZoo Parallel API, vector rewards.
- :class:`~hetnet_uav.env.vec.SwarmVecEnv` -- stable-baselines3 VecEnv, one slot per UAV.
"""

from .core import SwarmEnv
from .haps import DIRECTIVE_NAMES, IDLE, OFFLOAD, RECALL

__all__ = ["SwarmEnv", "DIRECTIVE_NAMES", "IDLE", "OFFLOAD", "RECALL", "HMOPOMDPParallelEnv", "SwarmVecEnv"]


def __getattr__(name):  # lazy: pettingzoo / SB3 only when asked for
    if name == "HMOPOMDPParallelEnv":
        from .parallel import HMOPOMDPParallelEnv

        return HMOPOMDPParallelEnv
    if name == "SwarmVecEnv":
        from .vec import SwarmVecEnv

        return SwarmVecEnv
    raise AttributeError(name)
