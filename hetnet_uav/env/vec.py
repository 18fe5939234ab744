"""``SwarmVecEnv``: the M UAVs as the slots of a stable-baselines3 ``VecEnv`` (parameter sharing).

SB3 semantics at a flight's end: ``done`` is True for that slot only, its
``info["terminal_observation"]`` is the last observation of the finished flight,
``info["TimeLimit.truncated"]`` tells a T_max truncation from a crash, and the returned
observation is already the replacement UAV's first one (the core respawned it). The scalar
reward is ``α_m · r_vec`` with the weights in force during the step; the vector is in
``info["reward_vector"]``. Works on any object with the ``SwarmEnv`` array API.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from .reward import scalarize


class SwarmVecEnv(VecEnv):
    """One VecEnv slot per UAV.

    :param env: a ``SwarmEnv`` (or a wrapper with its array API: ``num_uavs,
        observation_space, action_space, reset(seed), step(actions), weights``).
    """

    def __init__(self, env):
        self.env = env
        self.render_mode = None
        super().__init__(int(env.num_uavs), env.observation_space, env.action_space)
        self._actions: np.ndarray | None = None
        self.last_info: dict = {}
        self.episodes: list[dict] = []  # finished UAV-episodes of the last step_wait

    def reset(self) -> np.ndarray:
        seed = self._seeds[0]
        obs, info = self.env.reset(seed=seed)
        self._reset_seeds()
        self._reset_options()
        self.last_info = info
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions).reshape(self.num_envs)

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_async() must be called before step_wait()")
        alpha = np.array(self.env.weights, dtype=np.float64, copy=True)
        obs, r_vec, terminated, truncated, info = self.env.step(self._actions)
        self._actions = None
        scalar = info.get("scalar_reward")
        rewards = (scalar if scalar is not None else scalarize(r_vec, alpha)).astype(np.float32)
        dones = np.logical_or(terminated, truncated)
        final_obs = info.get("final_obs")
        infos: list[dict[str, Any]] = [{"reward_vector": r_vec[i]} for i in range(self.num_envs)]
        for i in np.flatnonzero(dones).tolist():
            infos[i]["terminal_observation"] = final_obs[i]
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        for ep in info.get("episodes", ()):
            infos[ep["uav"]]["uav_episode"] = ep
        self.episodes = list(info.get("episodes", ()))
        self.last_info = info
        return obs, rewards, dones, infos

    def close(self) -> None:
        self.env.close()

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        return list(self._get_indices(indices))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self.env, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Attributes belong to the one shared env: only all slots at once can be set."""
        if indices is not None and sorted(set(self._indices(indices))) != list(range(self.num_envs)):
            raise ValueError(f"set_attr({attr_name!r}): the {self.num_envs} slots share one env; "
                             "per-slot attributes cannot be set (use indices=None)")
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Calls the method once on the shared env; returns its result for every selected slot.

        With ``indices`` given, a method that takes an ``idx`` argument (e.g. ``set_weights``)
        receives the selected slots as ``idx``; any other method refuses per-slot calls.
        """
        import inspect

        fn = getattr(self.env, method_name)
        sel = self._indices(indices)
        if indices is not None and sorted(set(sel)) != list(range(self.num_envs)):
            try:
                takes_idx = "idx" in inspect.signature(fn).parameters
            except (TypeError, ValueError):
                takes_idx = False
            if not takes_idx:
                raise ValueError(f"env_method({method_name!r}): the slots share one env and the method has "
                                 "no idx argument; call it with indices=None")
            method_kwargs = {**method_kwargs, "idx": np.asarray(sel, dtype=np.int64)}
        result = fn(*method_args, **method_kwargs)
        return [result for _ in sel]

    def env_is_wrapped(self, wrapper_class, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]
