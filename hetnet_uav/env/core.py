"""``SwarmEnv``: the vectorized H-MO-POMDP core that every wrapper builds on.

It composes the swarm (``sim.swarm.QuadSwarm``) and the ITNTN (``radio.network.ITNTN``):
one :meth:`SwarmEnv.step` = motion primitives to the swarm, association requests and the
HAPS override to the radio, reward vectors, terminations / truncations, and the respawn of
every slot whose flight ended (so M UAVs always fly). Arrays are ``(M, ...)``; there is no
per-UAV Python loop on the step path (finished-episode dicts are built only for the
flights that end).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from .actions import HybridActionCodec
from .approach import closest_approach
from .haps import DIRECTIVE_NAMES, HapsDirectives, meta_observation
from .metrics import EpisodeAccumulator, crash_cause_codes
from .neighbours import NeighbourCache, nearest_neighbours
from .observation import ObservationBuilder, ObservationInputs
from .reward import CRASH_CAUSES, RewardModel, check_simplex, scalarize
from .zones import ZoneMap


class SwarmEnv:
    """M UAVs, each with a hybrid action and a vector reward; the HAPS level on top.

    :param cfg: the root config (``scenario``, ``physics``, ``radio``, ``env``, ``seed``).
    :param swarm: optional prebuilt swarm with the ``QuadSwarm`` interface (tests).
    :param network: optional prebuilt radio with the ``ITNTN`` interface (tests).
    """

    metadata = {"render_modes": []}
    render_mode = None

    def __init__(self, cfg, swarm=None, network=None):
        self.cfg = cfg
        self._d_safe_m = float(cfg.scenario.d_safe_m)  # cached: OmegaConf access costs ~µs per call
        sc = cfg.scenario
        self.num_uavs = int(sc.num_uavs)
        self.dt_s = float(cfg.physics.dt_s)
        self._seed = int(cfg.get("seed", 0) or 0)
        if swarm is None:
            from hetnet_uav.sim.swarm import QuadSwarm

            swarm = QuadSwarm(cfg.physics, sc, seed=self._seed)
        if network is None:
            from hetnet_uav.radio.network import ITNTN

            network = ITNTN(cfg.radio, sc, self.dt_s, seed=self._seed)
        self.swarm, self.network = swarm, network
        self.num_nodes = int(network.num_nodes)
        self.haps_index = int(network.haps_index)
        self.node_names = list(network.node_names)
        self.quota = np.asarray(network.quota, dtype=np.int64)
        self.num_primitives = int(swarm.num_primitives)
        self.primitive_names = list(swarm.primitive_names)
        self.codec = HybridActionCodec(self.num_primitives, self.num_nodes)
        self.n_actions = self.codec.n_actions

        self.airspace_size_m = np.asarray(list(sc.airspace_size_m), dtype=np.float64)
        ec = cfg.env
        self.obs_builder = ObservationBuilder(ec.observation, self.airspace_size_m, self.num_nodes,
                                              float(cfg.scenario.target_radius_m),
                                              swarm.primitive_velocity_mps, float(sc.d_safe_m))
        self.obs_dim = self.obs_builder.obs_dim
        if "node_rates" in self.obs_builder.slices:  # the only group that needs the node bandwidths
            self.obs_builder.set_rate_model(network.bandwidth_hz, self.haps_index, float(cfg.radio.haps.capacity_bps))
        self.reward_model = RewardModel(ec.reward)
        self._primitive_vel = np.asarray(swarm.primitive_velocity_mps, dtype=np.float64)  # (P, 3) set-points [m/s]
        self.target_radius_m = float(sc.target_radius_m)
        self.t_max_steps = max(1, int(round(float(sc.t_max_s) / self.dt_s)))
        self.haps_capacity_bps = float(cfg.radio.haps.capacity_bps)

        tbs_pos = np.asarray(network.node_pos_m, dtype=np.float64)[: self.haps_index]
        self.zones = ZoneMap(str(ec.zones), tbs_pos, self.airspace_size_m, tuple(ec.get("zone_grid", (2, 2))))
        self.num_zones = self.zones.num_zones
        self.haps = HapsDirectives(self.num_zones, self.zones.zone_tbs, self.num_nodes, self.quota, ec.haps)

        clip = self.obs_builder.clip
        self.observation_space = spaces.Box(-clip, clip, shape=(self.obs_dim,), dtype=np.float32)
        self.action_space = spaces.Discrete(self.n_actions)
        rho = self.reward_model.crash_penalty
        self.reward_space = spaces.Box(
            low=np.array([-np.inf, -np.inf, min(rho, 0.0) + min(self.reward_model.proximity_penalty, 0.0)
                          + min(self.reward_model.approach_penalty, 0.0)],
                         dtype=np.float32),
            high=np.array([1.0 if not (self.reward_model.progress_weight or self.reward_model.arrival_reward)
                           else np.inf, np.inf, 0.0], dtype=np.float32), dtype=np.float32,
        )
        self.weights = np.tile(self.reward_model.default_alpha, (self.num_uavs, 1))
        self.metrics = EpisodeAccumulator(self.num_uavs)
        self.step_count = 0
        self._link = None
        self._override_on = False
        self._zone = np.zeros(self.num_uavs, dtype=np.int64)
        self._last_sim = None
        # one neighbour search per state, shared by reward, observation and snapshot (env.neighbours)
        self._nb_cache = NeighbourCache(max(1, self.obs_builder.k), self.obs_builder.range_m)

    # ------------------------------------------------------------------ basics
    @property
    def sim_time_s(self) -> float:
        return self.step_count * self.dt_s

    @property
    def serving(self) -> np.ndarray:
        """Current serving node (M,) of every UAV."""
        return np.asarray(self._link.serving, dtype=np.int64)

    def split_action(self, a):
        """``a -> (primitive, node)`` (arrays or scalars)."""
        return self.codec.split(a)

    def join_action(self, primitive, node):
        """``(primitive, node) -> a``."""
        return self.codec.join(primitive, node)

    def set_weights(self, alpha, idx=None) -> None:
        """Set the reward weights α of UAVs ``idx`` (all if None); each row on the simplex (C5).

        :param alpha: (3,) for all selected UAVs or (k, 3) one row per selected UAV.
        """
        a = check_simplex(np.asarray(alpha, dtype=np.float64), "alpha")
        sel = np.arange(self.num_uavs) if idx is None else np.asarray(idx, dtype=np.int64).reshape(-1)
        if sel.size and (sel.min() < 0 or sel.max() >= self.num_uavs):
            raise ValueError(f"idx={sel.tolist()} outside [0, {self.num_uavs})")
        if a.ndim == 2 and a.shape[0] != sel.size:
            raise ValueError(f"alpha has {a.shape[0]} rows but idx selects {sel.size} UAVs")
        self.weights[sel] = a

    def set_parsed_weights(self, alpha: np.ndarray, idx: np.ndarray) -> None:
        """:meth:`set_weights` without the checks, for weights that are on the simplex by
        construction (``cognition.parsing.parse_weights``' results, ``(k, 3)``) and slots
        ``idx (k,)`` of this env: the cognition layer applies ~1000 per tick at M = 1000,
        where the checks cost as much as the rest of the write."""
        self.weights[idx] = alpha

    # ------------------------------------------------------------------ reset / step
    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """Start all M flights anew. Returns ``obs (M, obs_dim) float32`` and an info dict."""
        if seed is not None:
            self._seed = int(seed)
        sim_seed = radio_seed = None
        if seed is not None:  # independent streams for the swarm and the channel
            sim_seed, radio_seed = (int(v) for v in np.random.SeedSequence(int(seed)).generate_state(2))
        self.swarm.reset(seed=sim_seed)
        self._link = self.network.reset(self._radio_pos(), seed=radio_seed)
        self.haps.reset()
        if self._override_on:
            self.network.set_override(None, None)
            self._override_on = False
        self.weights[:] = self.reward_model.default_alpha
        self.metrics.reset()
        self.step_count = 0
        self._last_sim = None
        obs = self._observe()
        return obs, {"serving": self._link.serving.copy(), "load": np.asarray(self._link.load).copy()}

    def _dist_to_target(self) -> np.ndarray:
        """``(M,)`` distance of every UAV to its target [m]."""
        return np.linalg.norm(np.asarray(self.swarm.target_m) - np.asarray(self.swarm.pos_m), axis=1)

    def _radio_pos(self) -> np.ndarray:
        """Positions handed to the radio, clipped into the airspace (a crashed UAV may be outside)."""
        return np.clip(self.swarm.pos_m, 0.0, self.airspace_size_m)

    def _neighbours(self, moved: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The ``max(K, 1)`` nearest neighbours ``(idx, dist_m, in_range)`` of the current
        positions, searched once per state: the proximity penalty, the observation and
        :meth:`snapshot` share them (recomputed when the positions changed).

        :param moved: slots that alone moved since the last search (the respawned ones): a
            few are updated in O(M) each instead of a new O(M) grid search
            (:class:`~hetnet_uav.env.neighbours.NeighbourCache`).
        """
        return self._nb_cache.search(self.swarm.pos_m, moved)

    def _observe(self, radio_pos=None, moved=None, rows=None) -> np.ndarray:
        """Observations of the current state; ``moved``: only these slots moved since the
        last call (respawns), so only their zones are looked up again; ``rows``: build only
        these UAVs' rows ``(R, D)`` (zones are still looked up for all)."""
        sw, ln = self.swarm, self._link
        pos = np.asarray(sw.pos_m)
        if moved is not None and self._zone.shape == (self.num_uavs,):
            self._zone = self._zone.copy()  # the old array may sit in a caller's snapshot
            self._zone[moved] = self.zones.zone_of(np.clip(pos[moved], 0.0, self.airspace_size_m))
        else:
            self._zone = self.zones.zone_of(self._radio_pos() if radio_pos is None else radio_pos)
        x = ObservationInputs(
            pos_m=pos, vel_mps=np.asarray(sw.vel_mps), target_m=np.asarray(sw.target_m),
            serving=np.asarray(ln.serving), wr_mbps=np.asarray(ln.wr_mbps), sinr_db=np.asarray(ln.sinr_db),
            rsrp_dbm=np.asarray(ln.rsrp_dbm), load=np.asarray(ln.load), quota=self.quota, alpha=self.weights,
            directive=self.haps.directives[self._zone], quat_xyzw=np.asarray(sw.quat_xyzw),
            rates_rps=np.asarray(sw.rates_rps),
        )
        return self.obs_builder.build(x, self._neighbours() if "neighbours" in self.obs_builder.slices else None,
                                      rows=rows)

    def step(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Advance every UAV one control step ``dt_s``.

        :param actions: (M,) ints in ``[0, n_actions)``, ``a = primitive * N + node``.
        :return: ``obs (M, D) float32, reward_vec (M, 3) float32, terminated (M,) bool,
            truncated (M,) bool, info`` (see ``docs/architecture.md``). Slots whose flight ended
            are already respawned in ``obs``; their last observation is their row of
            ``info["final_obs"]`` (the other rows equal ``obs``).
        """
        if self._link is None:
            raise RuntimeError("call reset() before step()")
        a = self.codec.check(actions, self.num_uavs)
        prim, node = self.codec.split(a)
        alpha = self.weights.copy()
        self._apply_override()
        prev_dist = self._dist_to_target()  # from the state itself: stays right after swarm.set_state (tests)
        rm = self.reward_model
        prox = approach = None
        if rm.approach_penalty and self.num_uavs > 1:
            # the chosen primitive's predicted closest approach, from s: a risky command costs at once
            nb = self._neighbours()
            t_star, miss = closest_approach(self.swarm.pos_m, self.swarm.vel_mps, nb[0], nb[2],
                                            rm.approach_horizon_s, own_vel_mps=self._primitive_vel[prim])
            approach = rm.approach(t_star, miss, self._d_safe_m)

        sim = self.swarm.step(prim)
        self._last_sim = sim
        radio_pos = self._radio_pos()
        link = self.network.step(radio_pos, node)
        self._link = link
        self.step_count += 1

        dist = np.asarray(sim.dist_to_target_m, dtype=np.float64)
        reached = np.asarray(sim.reached, dtype=bool)
        r_tran = self.reward_model.transport(dist, np.asarray(sim.a_mot, dtype=np.float64), prev_dist, reached)
        causes = {c: np.asarray(getattr(sim, c), dtype=bool) for c in CRASH_CAUSES}
        crash = self.reward_model.crash_flags(causes)
        wr = np.asarray(link.wr_mbps, dtype=np.float64)
        if rm.proximity_penalty and self.num_uavs > 1:
            nb = self._neighbours()
            if self.reward_model.proximity_horizon_s > 0.0:
                t_star, miss = closest_approach(self.swarm.pos_m, self.swarm.vel_mps, nb[0], nb[2],
                                                self.reward_model.proximity_horizon_s)
                prox = self.reward_model.approach_proximity(t_star, miss, self._d_safe_m)
            else:
                prox = self.reward_model.proximity(nb[1][:, 0], self._d_safe_m)
        r_vec = self.reward_model.vector(r_tran, wr, crash, prox, approach)
        scalar = scalarize(r_vec, alpha)
        handover = np.asarray(link.handover, dtype=bool)
        rate = np.asarray(link.rate_bps, dtype=np.float64)
        load = np.asarray(link.load)
        over_quota = (load > self.quota)[np.asarray(link.serving)]  # soft admission lets n_c exceed Q_c
        self.metrics.update(r_tran, wr, rate, handover, scalar, alpha, reached, over_quota)

        terminated = np.asarray(sim.crashed, dtype=bool).copy()
        truncated = (self.metrics.steps >= self.t_max_steps) & ~terminated
        ended = terminated | truncated
        any_ended = bool(ended.any())
        if any_ended:
            idx = np.flatnonzero(ended)
            # the ended flights' last observation only: the respawns change every other row
            # (neighbours, loads), which are built once, after them
            last_obs = self._observe(radio_pos, rows=idx)
            obs = None
        else:
            obs = self._observe(radio_pos)
        load = np.asarray(link.load)
        info: dict[str, Any] = {
            "handover": handover, "rate_bps": rate, "wr_mbps": wr, "r_tran": r_tran, "crash": crash,
            "dist_to_target_m": dist, "serving": np.asarray(link.serving).copy(), "reached": reached,
            "refused": np.asarray(getattr(link, "refused", np.zeros(self.num_uavs, dtype=bool))),
            "separation_pairs": np.asarray(sim.separation_pairs),
            "scalar_reward": scalar, "alpha": alpha,
            "throughput_bps": float(link.throughput_bps), "load": load.copy(),
            "overload": np.asarray(link.overload).copy(), "haps_backhaul_bps": float(link.haps_backhaul_bps),
            "haps_reward": self.reward_model.haps_reward(rate, load, self.quota),
            "ended": ended, "final_obs": obs, "episodes": [], "sim_time_s": self.sim_time_s,
        }
        if any_ended:
            codes = crash_cause_codes(causes, self.num_uavs)
            info["crash_cause_code"] = codes
            info["episodes"] = self.metrics.finish(idx, codes, truncated, dist, self.sim_time_s)
            self.metrics.reset(idx)
            self.swarm.respawn(idx)
            out = self.network.reset_uavs(idx, self._radio_pos())
            if out is not None:
                self._link = out
            self.weights[idx] = self.reward_model.default_alpha
            self._neighbours(moved=idx)
            obs = self._observe(moved=idx)
            final_obs = obs.copy()
            final_obs[idx] = last_obs
            info["final_obs"] = final_obs
        return obs, r_vec, terminated, truncated, info

    def _apply_override(self) -> None:
        if self.haps.active:
            ln = self._link
            forced, forbidden = self.haps.override(self._zone, np.asarray(ln.serving), np.asarray(ln.load),
                                                   np.asarray(ln.sinr_db))
            self.network.set_override(forced, forbidden)
            self._override_on = True
        elif self._override_on:
            self.network.set_override(None, None)
            self._override_on = False

    # ------------------------------------------------------------------ HAPS level
    def zone_of_uav(self) -> np.ndarray:
        """Zone id (M,) of every UAV at its current position."""
        return self.zones.zone_of(self._radio_pos())

    def apply_haps_directive(self, directives) -> None:
        """Set the directive of every zone ``(Z,)`` in {0 Idle, 1 Offload, 2 Recall}; it persists
        until replaced and acts from the next :meth:`step` on (``docs/modeling/env.md``)."""
        self.haps.set(directives)

    def meta_observation(self) -> dict:
        """o_T^HAPS: loads vs Q_c, HAPS backhaul vs C_max, UAVs per zone (see ``haps.meta_observation``)."""
        ln = self._link
        if ln is None:
            raise RuntimeError("call reset() before meta_observation()")
        return meta_observation(
            node_names=self.node_names, load=ln.load, quota=self.quota, haps_backhaul_bps=ln.haps_backhaul_bps,
            haps_capacity_bps=self.haps_capacity_bps, throughput_bps=ln.throughput_bps,
            zone_of_uav=self._zone if self._zone is not None else self.zone_of_uav(),  # set by the last _observe
            serving=np.asarray(ln.serving), num_zones=self.num_zones,
            zone_names=self.zones.zone_names, zone_tbs=self.zones.zone_tbs, directives=self.haps.directives,
        )

    def haps_reward(self) -> float:
        """R_T^HAPS of the current association: η1 Σ_m R_m [Mbps] - η2 Σ_c max(0, n_c - Q_c)."""
        ln = self._link
        return self.reward_model.haps_reward(np.asarray(ln.rate_bps), np.asarray(ln.load), self.quota)

    # ------------------------------------------------------------------ for the cognition layer
    def snapshot(self) -> dict:
        """Arrays the cognition layer reads (copies): kinematics, neighbours, link, loads, zones."""
        sw, ln = self.swarm, self._link
        pos = np.asarray(sw.pos_m, dtype=np.float64)
        tgt = np.asarray(sw.target_m, dtype=np.float64)
        if self.obs_builder.use_numba:
            nb_idx, nb_dist, nb_mask = (a.copy() for a in self._neighbours())  # the observation's search
        else:
            nb_idx, nb_dist, nb_mask = nearest_neighbours(pos, max(1, self.obs_builder.k), self.obs_builder.range_m)
        zone = self._zone if self._zone is not None else self.zone_of_uav()  # set by the last _observe
        return {
            "sim_time_s": self.sim_time_s, "step_count": self.step_count,
            "pos_m": pos.copy(), "vel_mps": np.array(sw.vel_mps), "target_m": tgt.copy(),
            "dist_to_target_m": np.linalg.norm(tgt - pos, axis=1),
            "neighbour_idx": nb_idx, "neighbour_dist_m": nb_dist, "neighbour_in_range": nb_mask,
            "nearest_dist_m": nb_dist[:, 0].copy(),
            "serving": np.array(ln.serving), "wr_mbps": np.array(ln.wr_mbps),
            "rate_bps": np.array(ln.rate_bps), "handover": np.array(ln.handover),
            "sinr_db": np.array(ln.sinr_db), "load": np.array(ln.load),
            "quota": self.quota.copy(), "node_names": list(self.node_names),
            "weights": self.weights.copy(), "flight_steps": self.metrics.steps.copy(),
            "zone": zone, "zone_names": list(self.zones.zone_names),
            "directive": self.haps.directives[zone].copy(),
            "directive_names": list(DIRECTIVE_NAMES), "d_safe_m": self._d_safe_m,
        }

    def close(self) -> None:
        for obj in (self.swarm, self.network):
            fn = getattr(obj, "close", None)
            if callable(fn):
                fn()
