"""Greedy (or any) policy rollouts on the ``SwarmEnv`` array API, with an optional trajectory.

Used for ``eval.csv`` after training, for ``uav-hier eval``, and by the tests' random
baseline. Only flights that *end* inside the evaluation window produce a row; flights
still in the air when the window closes are dropped (they have no survival length yet).
"""

from __future__ import annotations

from typing import Callable

import numpy as np


def unwrap_core(env):
    """The innermost object that owns ``swarm`` and ``network`` (a SwarmEnv), following ``.env``."""
    seen = 0
    while not (hasattr(env, "swarm") and hasattr(env, "network")) and hasattr(env, "env") and seen < 16:
        env, seen = env.env, seen + 1
    return env


class TrajectoryRecorder:
    """Per-step arrays of one rollout for ``uav-hier render`` (``eval_trajectory.npz``).

    ``pos_m (T, M, 3)``, ``target_m (T, M, 3)``, ``serving (T, M)``, ``crashed (T, M)``,
    ``separation (T, M)``; at the step a flight ends, ``pos_m`` / ``target_m`` are that flight's
    (extrapolated one step from the previous frame), not the replacement UAV's spawn.
    """

    def __init__(self, env):
        self.core = unwrap_core(env)
        self.frames: dict[str, list] = {k: [] for k in ("pos_m", "target_m", "serving", "crashed", "separation")}
        self._prev_pos = self._prev_vel = self._prev_tgt = None

    def before_step(self) -> None:
        sw = self.core.swarm
        self._prev_pos = np.array(sw.pos_m, dtype=np.float64)
        self._prev_vel = np.array(sw.vel_mps, dtype=np.float64)
        self._prev_tgt = np.array(sw.target_m, dtype=np.float64)

    def after_step(self, terminated: np.ndarray, truncated: np.ndarray, info: dict) -> None:
        sw = self.core.swarm
        m = self._prev_pos.shape[0]
        pos = np.array(sw.pos_m, dtype=np.float64)
        tgt = np.array(sw.target_m, dtype=np.float64)
        ended = np.asarray(terminated, bool) | np.asarray(truncated, bool)
        pos[ended] = self._prev_pos[ended] + self._prev_vel[ended] * float(self.core.dt_s)
        tgt[ended] = self._prev_tgt[ended]
        sep = np.zeros(m, dtype=bool)
        pairs = np.asarray(info.get("separation_pairs", np.zeros((0, 2), int)), dtype=np.int64).reshape(-1, 2)
        sep[pairs.ravel()] = True
        self.frames["pos_m"].append(pos.astype(np.float32))
        self.frames["target_m"].append(tgt.astype(np.float32))
        self.frames["serving"].append(np.asarray(info["serving"], dtype=np.int16))
        self.frames["crashed"].append(np.asarray(terminated, dtype=bool))
        self.frames["separation"].append(sep)

    def arrays(self) -> dict[str, np.ndarray]:
        out = {k: np.stack(v) for k, v in self.frames.items()}
        out["node_pos_m"] = np.asarray(self.core.network.node_pos_m, dtype=np.float32)
        out["node_names"] = np.asarray(list(self.core.node_names), dtype=str)
        out["dt_s"] = np.float64(self.core.dt_s)
        return out

    def save(self, path) -> None:
        np.savez_compressed(path, **self.arrays())


def rollout(env, act: Callable[[np.ndarray], np.ndarray], seed: int, num_steps: int,
            trajectory: TrajectoryRecorder | None = None) -> list[dict]:
    """Run ``num_steps`` control steps of ``env`` (array API) from ``reset(seed)`` with ``act(obs) -> (M,)``.

    :return: the finished UAV-episode dicts in the order they ended (``global_step`` set to
        the step index at their end).
    """
    obs, _ = env.reset(seed=int(seed))
    rows: list[dict] = []
    for t in range(int(num_steps)):
        if trajectory is not None:
            trajectory.before_step()
        obs, _, terminated, truncated, info = env.step(np.asarray(act(obs)))
        if trajectory is not None:
            trajectory.after_step(terminated, truncated, info)
        for ep in info.get("episodes", ()):
            rows.append({**ep, "global_step": t + 1})
    return rows


def greedy_act(model) -> Callable[[np.ndarray], np.ndarray]:
    """``obs -> model.predict(obs, deterministic=True)`` actions."""
    return lambda obs: model.predict(obs, deterministic=True)[0]


def random_act(n_actions: int, seed: int = 0) -> Callable[[np.ndarray], np.ndarray]:
    """Uniformly random actions (the baseline the learners must beat)."""
    rng = np.random.default_rng(seed)
    return lambda obs: rng.integers(n_actions, size=obs.shape[0])
