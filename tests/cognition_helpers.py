"""Helpers for the cognition tests: a scripted stand-in of the SwarmEnv array API and
scripted LLM backends. Not a test module."""

from __future__ import annotations

import asyncio
import functools
import time

import numpy as np

from hetnet_uav.cognition.backends.base import Completion, LLMBackend


class FakeSwarmEnv:
    """The ``SwarmEnv`` array API with kinematics and link state set by the test.

    Reward vector per step = ``reward_vec`` (M, 3); flights listed in ``end_at[step]`` end
    (terminated) at that step; everything else is static unless the test changes it.
    """

    def __init__(self, num_uavs=3, dt_s=0.05, num_zones=2, num_tbs=2):
        self.num_uavs, self.dt_s, self.num_zones = num_uavs, dt_s, num_zones
        m = num_uavs
        self.node_names = [f"TBS-{i + 1}" for i in range(num_tbs)] + ["HAPS"]
        self.num_nodes = num_tbs + 1
        self.pos_m = np.stack([np.array([100.0 + 100.0 * i, 500.0, 100.0]) for i in range(m)])
        self.vel_mps = np.zeros((m, 3))
        self.target_m = self.pos_m + np.array([300.0, 0.0, 0.0])
        self.wr_mbps = np.full(m, 30.0)
        self.serving = np.zeros(m, dtype=np.int64)
        self.reward_vec = np.zeros((m, 3))
        self.weights = np.tile([1 / 3, 1 / 3, 1 / 3], (m, 1))
        self.default_alpha = np.array([1 / 3, 1 / 3, 1 / 3])
        self.load = np.zeros(self.num_nodes, dtype=np.int64)
        self.quota = np.full(self.num_nodes, 5, dtype=np.int64)
        self.zone_counts = np.zeros(num_zones, dtype=np.int64)
        self.directives_log: list[tuple[int, list[int]]] = []
        self.weights_log: list[np.ndarray] = []  # filled by tests
        self.end_at: dict[int, list[int]] = {}
        self.step_count = 0

    @property
    def sim_time_s(self):
        return self.step_count * self.dt_s

    def set_weights(self, alpha, idx=None):
        a = np.asarray(alpha, dtype=float)
        assert np.all(a >= 0) and np.allclose(a.sum(axis=-1), 1.0), a
        sel = np.arange(self.num_uavs) if idx is None else np.asarray(idx)
        self.weights[sel] = a

    def reset(self, seed=None):
        self.step_count = 0
        self.weights[:] = self.default_alpha
        return np.zeros((self.num_uavs, 4), dtype=np.float32), {}

    def step(self, actions):
        alpha = self.weights.copy()
        self.step_count += 1
        r = self.reward_vec.copy()
        scalar = (alpha * r).sum(axis=1)
        term = np.zeros(self.num_uavs, dtype=bool)
        ended = self.end_at.get(self.step_count, [])
        term[ended] = True
        episodes = [{"uav": int(u), "alpha_1": 0.0, "alpha_2": 0.0, "alpha_3": 0.0} for u in ended]
        if ended:
            self.weights[ended] = self.default_alpha
        info = {
            "scalar_reward": scalar,
            "alpha": alpha,
            "crash": term.copy(),
            "haps_reward": 1.0,
            "episodes": episodes,
        }
        return (
            np.zeros((self.num_uavs, 4), dtype=np.float32),
            r,
            term,
            np.zeros(self.num_uavs, dtype=bool),
            info,
        )

    def snapshot(self):
        return {
            "pos_m": self.pos_m.copy(),
            "vel_mps": self.vel_mps.copy(),
            "target_m": self.target_m.copy(),
            "dist_to_target_m": np.linalg.norm(self.target_m - self.pos_m, axis=1),
            "wr_mbps": self.wr_mbps.copy(),
            "serving": self.serving.copy(),
            "node_names": list(self.node_names),
        }

    def meta_observation(self):
        return {
            "node_names": list(self.node_names),
            "load": self.load.copy(),
            "quota": self.quota.copy(),
            "haps_backhaul_bps": 10e6,
            "haps_capacity_bps": 100e6,
            "uavs_per_zone": self.zone_counts.copy(),
            "zone_tbs": np.arange(self.num_zones),
        }

    def apply_haps_directive(self, directives):
        self.directives_log.append((self.step_count, [int(d) for d in directives]))

    def close(self):
        pass


class ScriptedBackend(LLMBackend):
    """Synchronous backend answering ``answer_fn(request)`` (a str, or None for an error)."""

    name = "scripted"

    def __init__(self, answer_fn):
        self.answer_fn = answer_fn
        self.requests = []

    def complete(self, request):
        self.requests.append(request)
        text = self.answer_fn(request)
        return Completion(text, None if text is not None else "scripted_error")


class SlowAsyncBackend(LLMBackend):
    """Asynchronous backend that answers ``answer`` after ``delay_s`` of wall time."""

    name = "slow"
    is_async = True

    def __init__(self, answer, delay_s):
        self.answer, self.delay_s = answer, delay_s
        self.requests = []

    async def acomplete(self, request):
        t0 = time.perf_counter()
        self.requests.append(request)
        await asyncio.sleep(self.delay_s)
        return Completion(self.answer, None, time.perf_counter() - t0)


def cfg_for(*overrides, num_uavs=3):
    """Composed config (cached: Hydra's compose costs about a second; do not mutate)."""
    return _cfg(tuple(overrides), num_uavs)


@functools.lru_cache(maxsize=64)
def _cfg(overrides, num_uavs):
    from hetnet_uav.config import compose

    return compose([f"scenario.num_uavs={num_uavs}", "method=hier_llm", *overrides])
