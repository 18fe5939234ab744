"""PettingZoo Parallel API over :class:`SwarmEnv`, with vector rewards (MOMAland convention).

Agents are flights: the first flight of slot i is ``uav_i``; when it ends (terminated or
truncated) the agent leaves ``agents`` and the replacement UAV that takes the slot joins as
``uav_i.1``, then ``uav_i.2`` ... (PettingZoo forbids reviving a finished agent).
``possible_agents`` lists every agent created so far. The joint episode ends (all agents
truncated) after ``max_cycles`` steps if set. Rewards are ``(3,)`` float32 vectors in
``reward_space(agent)``; :class:`~hetnet_uav.env.wrappers.ScalarizedParallelEnv` gives α · r.
"""

from __future__ import annotations

import numpy as np
from pettingzoo.utils.env import ParallelEnv

from .core import SwarmEnv


def agent_name(slot: int, generation: int) -> str:
    return f"uav_{slot}" if generation == 0 else f"uav_{slot}.{generation}"


class HMOPOMDPParallelEnv(ParallelEnv):
    """The H-MO-POMDP as a PettingZoo ``ParallelEnv``.

    :param cfg: root config (a :class:`SwarmEnv` is built from it), or
    :param env: an existing object with the ``SwarmEnv`` array API.
    :param max_cycles: joint-episode length in steps (None: until reset).
    """

    metadata = {"render_modes": [], "name": "hmopomdp_v0", "is_parallelizable": True}

    def __init__(self, cfg=None, env=None, max_cycles: int | None = None):
        if (cfg is None) == (env is None):
            raise ValueError("give exactly one of cfg or env")
        self.env = SwarmEnv(cfg) if env is None else env
        self.render_mode = None
        self.max_cycles = max_cycles
        m = self.env.num_uavs
        self._gen = np.zeros(m, dtype=np.int64)
        self._names = [agent_name(i, 0) for i in range(m)]
        self.possible_agents = list(self._names)
        self.agents: list[str] = []
        self._slot = {n: i for i, n in enumerate(self._names)}
        self._cycles = 0

    # spaces: one shared object per kind for every agent (PettingZoo checks identity); no
    # lru_cache, since agent names keep coming as flights are replaced
    def observation_space(self, agent):
        return self.env.observation_space

    def action_space(self, agent):
        return self.env.action_space

    def reward_space(self, agent):
        return self.env.reward_space

    @property
    def reward_spaces(self) -> dict:
        return {a: self.env.reward_space for a in self.agents}

    def slot_of(self, agent: str) -> int:
        """Slot (UAV index in the core arrays) of an agent name."""
        return self._slot[agent]

    def reset(self, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        m = self.env.num_uavs
        self._gen[:] = 0
        self._names = [agent_name(i, 0) for i in range(m)]
        self.possible_agents = list(self._names)
        self._slot = {n: i for i, n in enumerate(self._names)}
        self.agents = list(self._names)
        self._cycles = 0
        return ({a: obs[i] for i, a in enumerate(self.agents)},
                {a: {"serving": int(info["serving"][i])} for i, a in enumerate(self.agents)})

    def step(self, actions: dict):
        m = self.env.num_uavs
        # default for an agent without an action: hover (primitive 0) on its current node
        a = self.env.join_action(np.zeros(m, dtype=np.int64), self._serving())
        for name, act in actions.items():
            if name not in self._slot or self._names[self._slot[name]] != name:
                raise ValueError(f"action for unknown or finished agent {name!r}")
            a[self._slot[name]] = int(act)
        obs, r_vec, term, trunc, info = self.env.step(a)
        self._cycles += 1
        cut = self.max_cycles is not None and self._cycles >= self.max_cycles
        old = list(self._names)
        final_obs = info["final_obs"]
        observations, rewards, terminations, truncations, infos = {}, {}, {}, {}, {}
        ended = info["ended"]
        for i, name in enumerate(old):
            observations[name] = final_obs[i] if (ended[i] or cut) else obs[i]
            rewards[name] = r_vec[i]
            terminations[name] = bool(term[i])
            truncations[name] = bool(trunc[i]) or (cut and not term[i])
            infos[name] = {
                "handover": bool(info["handover"][i]), "rate_bps": float(info["rate_bps"][i]),
                "wr_mbps": float(info["wr_mbps"][i]), "r_tran": float(info["r_tran"][i]),
                "crash": float(info["crash"][i]), "dist_to_target_m": float(info["dist_to_target_m"][i]),
                "serving": int(info["serving"][i]), "slot": i,
            }
        for ep in info["episodes"]:
            infos[old[ep["uav"]]]["episode"] = ep
        if cut:
            self.agents = []
            return observations, rewards, terminations, truncations, infos
        for i in np.flatnonzero(ended).tolist():
            self._gen[i] += 1
            new = agent_name(i, int(self._gen[i]))
            self._names[i] = new
            self._slot[new] = i
            self.possible_agents.append(new)
            observations[new] = obs[i]
            rewards[new] = np.zeros(3, dtype=np.float32)
            terminations[new] = False
            truncations[new] = False
            infos[new] = {"slot": i, "spawned": True}
        self.agents = list(self._names)
        return observations, rewards, terminations, truncations, infos

    def _serving(self) -> np.ndarray:
        serving = getattr(self.env, "serving", None)
        return np.asarray(serving if serving is not None else self.env.snapshot()["serving"], dtype=np.int64)

    def state(self):
        return np.asarray(self.env.snapshot()["pos_m"], dtype=np.float32).reshape(-1)

    def close(self):
        self.env.close()
