"""Greedy (or any) policy rollouts on the ``SwarmEnv`` array API, with an optional trajectory.

Used for ``eval.csv`` after training, for ``uav-hier eval``, and by the tests' random
baseline. Every flight that *starts* inside the evaluation window produces exactly one row:
the rollout goes on after the window (at most T_max) until those flights have ended. Keeping
only the flights that happen to end inside the window would drop the long ones and bias
survival towards early crashes.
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
        self.frames: dict[str, list] = {k: [] for k in ("pos_m", "target_m", "serving", "crashed", "separation",
                                                         "haps_reward")}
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
        self.frames["haps_reward"].append(np.float32(info.get("haps_reward", np.nan)))  # R_T^HAPS of this step

    def arrays(self) -> dict[str, np.ndarray]:
        out = {k: np.stack(v) for k, v in self.frames.items()}
        out["node_pos_m"] = np.asarray(self.core.network.node_pos_m, dtype=np.float32)
        out["node_names"] = np.asarray(list(self.core.node_names), dtype=str)
        out["dt_s"] = np.float64(self.core.dt_s)
        return out

    def save(self, path) -> None:
        np.savez_compressed(path, **self.arrays())


def rollout(env, act: Callable[[np.ndarray], np.ndarray], seed: int, num_steps: int,
            trajectory: TrajectoryRecorder | None = None, max_extra_steps: int | None = None) -> list[dict]:
    """Run ``env`` (array API) from ``reset(seed)`` with ``act(obs) -> (M,)`` and return one
    finished UAV-episode dict for every flight that started within the first ``num_steps``
    control steps (``global_step`` = the step index at its end), in the order they ended.

    After the window the rollout continues until every such flight has ended; flights
    spawned after the window are not recorded. ``max_extra_steps`` bounds that tail (default:
    the env's T_max in steps, which every flight ends by). ``trajectory`` records the window.
    """
    obs, _ = env.reset(seed=int(seed))
    m = int(obs.shape[0])
    window = int(num_steps)
    if max_extra_steps is None:
        core = unwrap_core(env)
        max_extra_steps = int(np.ceil(float(core.cfg.scenario.t_max_s) / float(core.dt_s))) + 1
    started = np.zeros(m, dtype=np.int64)  # step at which each slot's current flight started
    rows: list[dict] = []
    t = 0
    while t < window or (started < window).any():
        if t >= window + max_extra_steps:
            break
        record = trajectory is not None and t < window  # the trajectory covers the window only
        if record:
            trajectory.before_step()
        obs, _, terminated, truncated, info = env.step(np.asarray(act(obs)))
        if record:
            trajectory.after_step(terminated, truncated, info)
        t += 1
        for ep in info.get("episodes", ()):
            if started[int(ep["uav"])] < window:
                rows.append({**ep, "global_step": t})
        ended = np.asarray(terminated, dtype=bool) | np.asarray(truncated, dtype=bool)
        started[ended] = t
    return rows


def greedy_act(model) -> Callable[[np.ndarray], np.ndarray]:
    """``obs -> model.predict(obs, deterministic=True)`` actions."""
    return lambda obs: model.predict(obs, deterministic=True)[0]


def motion_dither_act(act: Callable[[np.ndarray], np.ndarray], epsilon: float, num_primitives: int,
                      num_nodes: int, seed: int = 0) -> Callable[[np.ndarray], np.ndarray]:
    """``act`` with each UAV's motion primitive replaced by a uniformly random one with probability
    ``epsilon`` (its own coin per UAV and step), the node choice kept: the motion noise of the end of
    training (exploration_final_eps) without its random handovers. A diagnostic of greedy fixed
    points (a UAV that hovers short of its target because hovering leaves its observation unchanged).

    Actions are ``a = primitive * num_nodes + node`` (``env.actions.HybridActionCodec``).
    """
    rng = np.random.default_rng(seed)

    def dithered(obs: np.ndarray) -> np.ndarray:
        a = np.asarray(act(obs), dtype=np.int64).copy()
        coin = rng.random(a.shape[0]) < epsilon
        if coin.any():
            node = a[coin] % num_nodes
            a[coin] = rng.integers(num_primitives, size=int(coin.sum())) * num_nodes + node
        return a

    return dithered


def random_act(n_actions: int, seed: int = 0) -> Callable[[np.ndarray], np.ndarray]:
    """Uniformly random actions (the baseline the learners must beat)."""
    rng = np.random.default_rng(seed)
    return lambda obs: rng.integers(n_actions, size=obs.shape[0])
