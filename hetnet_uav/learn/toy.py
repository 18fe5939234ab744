"""A tiny multi-slot VecEnv with vector rewards, for tests and benchmarks of the learners.

Each of ``num_envs`` slots is a walker on the integer line ``0 .. length``. Action
``a = move * 2 + node`` with ``move`` in {0: left, 1: right} and ``node`` in {0, 1}.
Reward vector ``[progress, link, crash]``:

- ``progress = +1`` on reaching ``length`` (terminated), else ``-0.01``;
- ``link = 1`` if ``node`` equals the "good" node (0 on the left half, 1 on the right
  half), else 0;
- ``crash = -1`` when stepping left from 0 (terminated).

Flights are truncated after ``max_steps`` (``info["TimeLimit.truncated"]``). The scalar
reward is ``weights . r_vec``; ``info["reward_vector"]`` carries the vector, ``info["episodes"]``
(on slot 0's info) the finished flights' dicts like SwarmVecEnv.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv


class ToyVecEnv(VecEnv):
    """See module docstring. Observation ``(num_envs, 3)``: ``[x / length, x == 0, x >= length / 2]``."""

    def __init__(self, num_envs: int = 4, length: int = 6, max_steps: int = 30, weights=(0.6, 0.2, 0.2), seed: int = 0):
        self.render_mode = None
        super().__init__(num_envs, spaces.Box(0.0, 1.0, (3,), np.float32), spaces.Discrete(4))
        self.length, self.max_steps = int(length), int(max_steps)
        self.weights = np.asarray(weights, np.float32)
        self.rng = np.random.default_rng(seed)
        self.x = np.zeros(num_envs, int)
        self.t = np.zeros(num_envs, int)
        self.ret = np.zeros((num_envs, 3))
        self.step_count = 0
        self._actions = np.zeros(num_envs, int)

    def _obs(self) -> np.ndarray:
        x = self.x.astype(np.float32)
        return np.stack([x / self.length, (self.x == 0), (self.x >= self.length / 2)], axis=1).astype(np.float32)

    def reset(self):
        self.x[:] = 1
        self.t[:] = 0
        self.ret[:] = 0
        return self._obs()

    def step_async(self, actions) -> None:
        self._actions = np.asarray(actions, int).reshape(self.num_envs)

    def step_wait(self):
        move, node = self._actions // 2, self._actions % 2
        good_node = (self.x >= self.length / 2).astype(int)
        crash = (move == 0) & (self.x == 0)
        self.x = np.clip(self.x + np.where(move == 1, 1, -1), 0, self.length)
        reached = self.x >= self.length
        self.t += 1
        self.step_count += 1
        r = np.zeros((self.num_envs, 3), np.float32)
        r[:, 0] = np.where(reached, 1.0, -0.01)
        r[:, 1] = (node == good_node).astype(np.float32)
        r[:, 2] = np.where(crash, -1.0, 0.0)
        self.ret += r
        terminated = crash | reached
        truncated = (self.t >= self.max_steps) & ~terminated
        done = terminated | truncated
        obs = self._obs()
        infos = [{"reward_vector": r[i].copy()} for i in range(self.num_envs)]
        episodes = []
        for i in np.flatnonzero(done):
            infos[i]["terminal_observation"] = obs[i].copy()
            infos[i]["TimeLimit.truncated"] = bool(truncated[i])
            episodes.append({"uav": int(i), "transport_reward": float(self.ret[i, 0]), "survival_steps": int(self.t[i]),
                             "comm_reward": float(self.ret[i, 1] / self.t[i]), "collision": int(crash[i]),
                             "truncated": int(truncated[i]), "reached_target": int(reached[i])})
        infos[0]["episodes"] = episodes
        self.x[done], self.t[done], self.ret[done] = 1, 0, 0
        return self._obs(), r @ self.weights, done, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name, indices=None):
        return [getattr(self, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name, value, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name, *args, indices=None, **kwargs):
        return [getattr(self, method_name)(*args, **kwargs)] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._get_indices(indices))

    def seed(self, seed=None):
        self.rng = np.random.default_rng(seed)
        return [seed] * self.num_envs
