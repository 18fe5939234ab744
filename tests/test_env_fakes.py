"""Test doubles with the documented ``QuadSwarm`` / ``ITNTN`` interfaces (docs/architecture.md).

``KinematicSwarm``: point masses, primitive -> constant velocity, so reward and termination
tests control every number exactly. ``FixedNetwork``: a radio whose link quantities are set
by the test. Only used by tests/test_env_*.py.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PRIMITIVES = {"hover": (0, 0, 0), "+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0),
              "+z": (0, 0, 1), "-z": (0, 0, -1)}


@dataclass
class FakeSimStep:
    a_mot: np.ndarray
    separation: np.ndarray
    separation_pairs: np.ndarray
    ground: np.ndarray
    out_of_bounds: np.ndarray
    obstacle: np.ndarray
    flipped: np.ndarray
    crashed: np.ndarray
    dist_to_target_m: np.ndarray
    reached: np.ndarray


class KinematicSwarm:
    """x += v dt with v = speed * direction(primitive); a_mot = a_mot_of_primitive[p]."""

    def __init__(self, num_uavs, size_m=(1000.0, 1000.0, 300.0), d_safe_m=5.0, dt_s=0.05, speed_mps=10.0,
                 target_radius_m=10.0, seed=0):
        self.num_uavs, self.size_m, self.d_safe_m = num_uavs, np.asarray(size_m, float), d_safe_m
        self.dt_s, self.speed_mps, self.target_radius_m = dt_s, speed_mps, target_radius_m
        self.primitive_names = list(PRIMITIVES)
        self.num_primitives = len(PRIMITIVES)
        self._dirs = np.array(list(PRIMITIVES.values()), float)
        self.primitive_velocity_mps = speed_mps * self._dirs
        self.a_mot_of_primitive = np.zeros((self.num_primitives, 4))
        self.a_mot_of_primitive[1:] = 0.5
        self.seed = seed
        self.reset(seed)

    def _sample(self, k):
        lo, hi = np.array([50.0, 50.0, 60.0]), self.size_m - np.array([50.0, 50.0, 60.0])
        spawn = self.rng.uniform(lo, hi, (k, 3))
        target = self.rng.uniform(lo, hi, (k, 3))
        return spawn, target

    def reset(self, seed=None):
        self.rng = np.random.default_rng(self.seed if seed is None else seed)
        m = self.num_uavs
        self.pos_m, self.target_m = self._sample(m)
        self.pos_m[:, 0] = 100.0 + 20.0 * np.arange(m)  # well separated
        self.spawn_m = self.pos_m.copy()
        self.vel_mps = np.zeros((m, 3))
        self.quat_xyzw = np.tile([0.0, 0.0, 0.0, 1.0], (m, 1))
        self.rates_rps = np.zeros((m, 3))
        self.a_mot = np.zeros((m, 4))
        self.respawned = []

    def set_state(self, idx, pos_m=None, vel_mps=None, target_m=None):
        idx = np.asarray(idx)
        if pos_m is not None:
            self.pos_m[idx] = pos_m
        if vel_mps is not None:
            self.vel_mps[idx] = vel_mps
        if target_m is not None:
            self.target_m[idx] = target_m

    def step(self, primitive):
        p = np.asarray(primitive)
        self.vel_mps = self.speed_mps * self._dirs[p]
        self.pos_m = self.pos_m + self.vel_mps * self.dt_s
        self.a_mot = self.a_mot_of_primitive[p]
        m = self.num_uavs
        d = np.linalg.norm(self.pos_m[:, None] - self.pos_m[None], axis=2)
        np.fill_diagonal(d, np.inf)
        ii, jj = np.nonzero(np.triu(d < self.d_safe_m))
        sep = np.zeros(m, bool)
        sep[ii] = sep[jj] = True
        ground = self.pos_m[:, 2] <= 0.0
        oob = ((self.pos_m < 0) | (self.pos_m > self.size_m)).any(1) & ~ground
        none = np.zeros(m, bool)
        dist = np.linalg.norm(self.target_m - self.pos_m, axis=1)
        return FakeSimStep(self.a_mot.copy(), sep, np.stack([ii, jj], 1), ground, oob, none.copy(), none.copy(),
                           sep | ground | oob, dist, dist <= self.target_radius_m)

    def respawn(self, idx):
        idx = np.asarray(idx)
        self.respawned.append(idx.tolist())
        spawn, target = self._sample(idx.size)
        spawn[:, 0] = 100.0 + 20.0 * idx + 7.0  # away from the others
        spawn[:, 1] = 950.0
        self.pos_m[idx], self.target_m[idx], self.spawn_m[idx] = spawn, target, spawn
        self.vel_mps[idx] = 0.0


@dataclass
class FakeLink:
    serving: np.ndarray
    handover: np.ndarray
    refused: np.ndarray
    sinr_db: np.ndarray
    rsrp_dbm: np.ndarray
    rate_bps: np.ndarray
    wr_mbps: np.ndarray
    load: np.ndarray
    overload: np.ndarray
    haps_backhaul_bps: float
    haps_demand_bps: float
    throughput_bps: float


class FixedNetwork:
    """Grants every request; rate_bps[m] = self.rate_of_node[serving]; gamma = 5 Mbps per handover."""

    def __init__(self, num_uavs, num_tbs=2, quota=5, gamma_mbps=5.0):
        self.num_uavs = num_uavs
        self.num_nodes = num_tbs + 1
        self.haps_index = num_tbs
        self.node_pos_m = np.array([[250.0 + 500.0 * i, 500.0, 25.0] for i in range(num_tbs)] + [[500, 500, 2e4]])
        self.node_names = [f"TBS-{i + 1}" for i in range(num_tbs)] + ["HAPS"]
        self.quota = np.full(self.num_nodes, quota)
        self.gamma_mbps = gamma_mbps
        self.rate_of_node = 1e6 * (10.0 + 10.0 * np.arange(self.num_nodes))
        self.sinr_db = np.zeros((num_uavs, self.num_nodes))
        self.initial = np.zeros(num_uavs, dtype=np.int64)
        self.forced = self.forbidden = None
        self.override_calls = 0

    def _state(self, handover):
        s = self.serving
        rate = self.rate_of_node[s]
        load = np.bincount(s, minlength=self.num_nodes)
        wr = rate / 1e6 - self.gamma_mbps * handover
        haps = float(rate[s == self.haps_index].sum())
        self.last = FakeLink(s.copy(), handover, np.zeros_like(handover), self.sinr_db.copy(),
                             self.sinr_db - 80.0, rate, wr, load, np.maximum(load - self.quota, 0), haps, haps,
                             float(rate.sum()))
        return self.last

    def reset(self, pos_m, seed=None):
        self.serving = self.initial.copy()
        return self._state(np.zeros(self.num_uavs, bool))

    def step(self, pos_m, requested):
        req = np.asarray(requested).copy()
        if self.forced is not None:
            req = np.where(self.forced >= 0, self.forced, req)
        if self.forbidden is not None:
            block = self.forbidden[np.arange(self.num_uavs), req] & ((self.forced is None) | (self.forced < 0))
            req = np.where(block, self.serving, req)
        ho = req != self.serving
        self.serving = req
        return self._state(ho)

    def reset_uavs(self, idx, pos_m):
        self.serving[np.asarray(idx)] = self.initial[np.asarray(idx)]
        ho = self.last.handover.copy()
        ho[np.asarray(idx)] = False
        return self._state(ho)

    def set_override(self, forced=None, forbidden=None):
        self.override_calls += 1
        self.forced, self.forbidden = forced, forbidden
