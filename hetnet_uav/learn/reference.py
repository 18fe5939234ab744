"""Reference policies: methods without learning that every learned method is read against.

- ``random``: uniform random hybrid actions.
- ``hover_best_node``: hover in place; choose the serving node by :class:`A3Association`.
- ``scripted``: the classical controller a network engineer would build. Motion: the
  primitive that brings the UAV closest to its target over a short look-ahead; with
  ``method.avoid_neighbours`` (default) a separation rule overrides it when a neighbour's
  predicted closest approach falls inside ``avoid_margin_factor * d_safe`` (right-hand
  rule for the tie of a head-on encounter). Association: :class:`A3Association`.

Each policy is bound to one env (the ``SwarmEnv`` array API, optionally wrapped) and reads
its state through ``learn.evaluate.unwrap_core``; ``policy(obs) -> actions (M,)`` is the
``act`` callable of :func:`hetnet_uav.learn.evaluate.rollout`. Everything is vectorized
over UAVs, primitives and neighbours.
"""

from __future__ import annotations

import numpy as np

from hetnet_uav.env.observation import estimated_rate_mbps

from .evaluate import unwrap_core

REFERENCE_METHODS = ("random", "hover_best_node", "scripted")


def reference_label(method_cfg) -> str:
    """The method column of a reference run: ``scripted_naive`` for scripted without avoidance."""
    name = str(method_cfg.name)
    if name == "scripted" and not bool(method_cfg.get("avoid_neighbours", True)):
        return "scripted_naive"
    return name


class A3Association:
    """Best estimated rate under load and the HAPS cap, switched with A3-style hysteresis and
    time-to-trigger (3GPP TS 38.331 event A3, on rate instead of RSRP).

    Estimated rate of node c for UAV m: ``B_c / n_c' * log2(1 + SINR_mc)`` with ``n_c'`` the
    node's load counting m (equal bandwidth sharing), and for the HAPS at most
    ``C_max / n_H'``. A UAV requests a handover to its best candidate once that candidate has
    beaten the serving node's estimate by ``hysteresis_mbps`` for ``time_to_trigger_s``
    without interruption.

    :param core: the ``SwarmEnv``.
    :param hysteresis_mbps: A3 offset [Mbps].
    :param time_to_trigger_s: TTT [s]; 0 switches at the first step the condition holds.
    """

    def __init__(self, core, hysteresis_mbps: float, time_to_trigger_s: float):
        self.core = core
        self.hysteresis_mbps = float(hysteresis_mbps)
        self.ttt_steps = int(np.ceil(float(time_to_trigger_s) / float(core.dt_s) - 1e-9))
        n = int(core.num_nodes)
        net = core.network
        self.bandwidth_hz = np.asarray(net.bandwidth_hz, dtype=np.float64).reshape(-1)
        if self.bandwidth_hz.size == 1:
            self.bandwidth_hz = np.full(n, float(self.bandwidth_hz[0]))
        self.haps = int(core.haps_index)
        self.haps_cap_bps = float(core.haps_capacity_bps)
        m = int(core.num_uavs)
        self._candidate = np.full(m, -1, dtype=np.int64)
        self._held = np.zeros(m, dtype=np.int64)

    def estimated_rate_mbps(self) -> np.ndarray:
        """``(M, N)`` rate each UAV would get on each node at the current loads [Mbps]."""
        link = self.core._link
        return estimated_rate_mbps(link.sinr_db, link.serving, link.load, self.bandwidth_hz, self.haps,
                                   self.haps_cap_bps)

    def __call__(self) -> np.ndarray:
        """``(M,)`` requested node per UAV (its serving node unless A3 + TTT fired)."""
        core = self.core
        serving = np.asarray(core._link.serving, dtype=np.int64)
        new_flight = np.asarray(core.metrics.steps) == 0
        self._held[new_flight] = 0
        self._candidate[new_flight] = -1
        rate = self.estimated_rate_mbps()
        best = np.argmax(rate, axis=1)
        rows = np.arange(serving.size)
        better = (best != serving) & (rate[rows, best] > rate[rows, serving] + self.hysteresis_mbps)
        same = better & (best == self._candidate)
        self._held = np.where(same, self._held + 1, np.where(better, 1, 0))
        self._candidate = np.where(better, best, -1)
        fire = better & (self._held >= max(self.ttt_steps, 1))
        self._held[fire] = 0
        return np.where(fire, best, serving)


class _ReferencePolicy:
    """Base: bound to one env; ``policy(obs) -> (M,) actions``."""

    def __init__(self, env, method_cfg, seed: int = 0):
        self.env = env
        self.core = unwrap_core(env)
        self.cfg = method_cfg
        self.rng = np.random.default_rng(seed)

    def __call__(self, obs) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def _association(self) -> A3Association:
        return A3Association(self.core, float(self.cfg.get("handover_hysteresis_mbps", 5.0)),
                             float(self.cfg.get("time_to_trigger_s", 0.2)))


class RandomPolicy(_ReferencePolicy):
    """Uniform random hybrid actions."""

    def __call__(self, obs) -> np.ndarray:
        return self.rng.integers(int(self.core.n_actions), size=int(self.core.num_uavs))


class HoverBestNodePolicy(_ReferencePolicy):
    """Hover where the flight spawned; serving node by :class:`A3Association`."""

    def __init__(self, env, method_cfg, seed: int = 0):
        super().__init__(env, method_cfg, seed)
        names = list(self.core.primitive_names)
        if "hover" not in names:
            raise ValueError("method=hover_best_node needs a 'hover' primitive in physics.controller.primitives")
        self.hover = names.index("hover")
        self.assoc = self._association()

    def __call__(self, obs) -> np.ndarray:
        node = self.assoc()
        return self.core.join_action(np.full(node.shape, self.hover, dtype=np.int64), node)


class ScriptedPolicy(_ReferencePolicy):
    """Go to target (+ separation keeping when ``method.avoid_neighbours``) and A3 association.

    Motion: every primitive p is scored by the distance to the target after
    ``lookahead_s`` at its set-point velocity v_p; the closest wins (hover once inside the
    target radius). Separation: for the K nearest neighbours within ``avoid_range_factor *
    d_safe``, the closest approach over ``avoid_horizon_s`` is predicted for every primitive
    (own velocity v_p, the neighbour's current velocity). Primitives whose closest approach
    stays above ``avoid_margin_factor * d_safe`` are allowed; among them the best for the
    target wins, with a small preference for moving to the right of the heading (resolves the
    symmetric head-on case); if none is allowed, the one with the largest closest approach.
    """

    def __init__(self, env, method_cfg, seed: int = 0):
        super().__init__(env, method_cfg, seed)
        core = self.core
        self.avoid = bool(method_cfg.get("avoid_neighbours", True))
        self.lookahead_s = float(method_cfg.get("lookahead_s", 0.5))
        self.avoid_range_m = float(method_cfg.get("avoid_range_factor", 8.0)) * core._d_safe_m
        self.margin_m = float(method_cfg.get("avoid_margin_factor", 2.0)) * core._d_safe_m
        self.horizon_s = float(method_cfg.get("avoid_horizon_s", 2.0))
        self.target_radius_m = float(core.target_radius_m)
        self.vel_p = np.asarray(core.swarm.primitives.velocity_mps, dtype=np.float64)  # (P, 3)
        names = list(core.primitive_names)
        self.hover = names.index("hover") if "hover" in names else int(np.argmin(np.linalg.norm(self.vel_p, axis=1)))
        self._t = np.linspace(0.0, self.horizon_s, 9)[1:]  # (T,) look-ahead samples [s]
        self.assoc = self._association()

    def motion(self) -> np.ndarray:
        """``(M,)`` primitive ids."""
        core = self.core
        sw = core.swarm
        pos = np.asarray(sw.pos_m, dtype=np.float64)
        to_target = np.asarray(sw.target_m, dtype=np.float64) - pos  # (M, 3)
        dist = np.linalg.norm(to_target, axis=1)
        # distance to target after the look-ahead for each primitive: (M, P)
        after = np.linalg.norm(to_target[:, None, :] - self.vel_p[None, :, :] * self.lookahead_s, axis=2)
        score = after - dist[:, None]  # < 0: gets closer [m]
        choice = np.argmin(score, axis=1)
        choice[dist <= 0.5 * self.target_radius_m] = self.hover
        if not self.avoid or core.num_uavs < 2:
            return choice
        from hetnet_uav.env.neighbours import nearest_neighbours_compiled

        k = min(4, core.num_uavs - 1)
        nb_idx, nb_dist, nb_ok = nearest_neighbours_compiled(pos, k, self.avoid_range_m)
        if not nb_ok.any():
            return choice
        vel = np.asarray(sw.vel_mps, dtype=np.float64)
        j = np.where(nb_ok, nb_idx, 0)
        rel_pos = pos[j] - pos[:, None, :]  # (M, K, 3) neighbour relative to me
        rel_vel_nb = vel[j]  # (M, K, 3)
        # relative position at time t if I fly primitive p: r + (v_j - v_p) t  -> (M, P, K, T, 3)
        dv = rel_vel_nb[:, None, :, :] - self.vel_p[None, :, None, :]
        traj = rel_pos[:, None, :, None, :] + dv[:, :, :, None, :] * self._t[None, None, None, :, None]
        d_min = np.linalg.norm(traj, axis=4).min(axis=3)  # (M, P, K)
        d_min = np.where(nb_ok[:, None, :], d_min, np.inf).min(axis=2)  # (M, P)
        threatened = (d_min[np.arange(core.num_uavs), choice] < self.margin_m)
        if not threatened.any():
            return choice
        # right of the heading to the target (horizontal): r = (h_y, -h_x)
        h = to_target[:, :2] / np.maximum(np.linalg.norm(to_target[:, :2], axis=1, keepdims=True), 1e-9)
        right = np.stack([h[:, 1], -h[:, 0]], axis=1)
        right_bonus = (self.vel_p[None, :, :2] * right[:, None, :]).sum(axis=2)  # (M, P) [m/s]
        allowed = d_min >= self.margin_m
        pref = score - 0.05 * self.lookahead_s * right_bonus
        safe_choice = np.argmin(np.where(allowed, pref, np.inf), axis=1)
        none_ok = ~allowed.any(axis=1)
        safe_choice = np.where(none_ok, np.argmax(d_min, axis=1), safe_choice)
        return np.where(threatened, safe_choice, choice)

    def __call__(self, obs) -> np.ndarray:
        return self.core.join_action(self.motion(), self.assoc())


POLICIES = {"random": RandomPolicy, "hover_best_node": HoverBestNodePolicy, "scripted": ScriptedPolicy}


def make_reference_policy(env, method_cfg, seed: int = 0) -> _ReferencePolicy:
    """The reference policy of ``method_cfg.name`` bound to ``env``."""
    name = str(method_cfg.name)
    if name not in POLICIES:
        raise ValueError(f"method.name={name!r} is not a reference method; allowed: {', '.join(POLICIES)}")
    return POLICIES[name](env, method_cfg, seed)
