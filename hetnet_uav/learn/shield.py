"""A separation shield for learned policies: replaces a motion primitive whose predicted closest
approach to a neighbour falls inside a margin (Alshiekh et al., "Safe reinforcement learning
via shielding", AAAI 2018: a shield after the policy, before the plant).

The shield reads only the UAV's own observation o_t^m (the ``own_state``, ``target``,
``neighbours`` groups of :class:`hetnet_uav.env.observation.ObservationBuilder`), so it runs
wherever the policy runs (training, evaluation, a resumed model) with no access to the
simulator. It changes only the primitive; the node choice (tele part of the hybrid action)
is left as the policy asked.

For every primitive p with set-point velocity v_p and every observed neighbour j, the
relative position under constant velocities is ``r(t) = r_j + (v_j - v_p) t``; its closest
approach over ``[0, horizon_s]`` is exact (``t* = clip(-r.dv / |dv|^2, 0, H)``). A primitive is
*allowed* when every neighbour's closest approach stays at or above ``margin_m`` and the
position after ``horizon_s`` stays inside the airspace (``bounds_margin_m`` from each face,
ground included). If the requested primitive is allowed it is kept; otherwise the allowed
primitive with the most speed along the requested direction wins, with a small preference
for the right of the heading to the target (so that both UAVs of a head-on pair keep right,
as the scripted controller does, instead of both waiting); if none is allowed, the
primitive with the largest closest approach.
"""

from __future__ import annotations

import numpy as np
import torch as th


class SeparationShield:
    """``shield(obs (n, D), actions (n,)) -> actions (n,)`` on the flat hybrid action ``p * N + c``.

    :param slices: the observation builder's ``slices`` (``own_state`` and ``neighbours`` are required).
    :param num_neighbours: K, neighbours in the observation.
    :param sensing_range_m: scale of the neighbours' relative position [m].
    :param velocity_scale_mps: scale of own and relative velocities [m/s].
    :param airspace_size_m: ``(3,)`` airspace extent [m] (scale of the own position and target).
    :param target_near_scale_m: scale of the ``target_near`` group [m] (used if ``target`` is off).
    :param primitive_velocity_mps: ``(P, 3)`` set-point velocity of each primitive [m/s].
    :param num_nodes: N, node choices per primitive in the flat action.
    :param margin_m: closest approach a primitive must keep to every neighbour [m].
    :param horizon_s: look-ahead of the closest-approach prediction [s].
    :param bounds_margin_m: distance to keep from the airspace faces after ``horizon_s`` [m].
    """

    def __init__(self, slices: dict, num_neighbours: int, sensing_range_m: float, velocity_scale_mps: float,
                 airspace_size_m, target_near_scale_m: float, primitive_velocity_mps: np.ndarray,
                 num_nodes: int, margin_m: float, horizon_s: float, bounds_margin_m: float):
        for group in ("own_state", "neighbours"):
            if group not in slices:
                raise ValueError(f"learner.shield: needs the env.observation.{group} features; "
                                 f"enable them or set learner.shield.enabled=false")
        if margin_m <= 0 or horizon_s <= 0:
            raise ValueError(f"learner.shield: margin_factor and horizon_s must be > 0 (got {margin_m} m, {horizon_s} s)")
        self.own = int(slices["own_state"].start)
        self.nb = int(slices["neighbours"].start)
        self.target = int(slices["target"].start) if "target" in slices else None
        self.target_near = int(slices["target_near"].start) if "target_near" in slices else None
        self.k = int(num_neighbours)
        self.range_m = float(sensing_range_m)
        self.v_scale = float(velocity_scale_mps)
        self.size_m = np.asarray(airspace_size_m, dtype=np.float64).reshape(3)
        self.near_scale_m = float(target_near_scale_m)
        self.vel_p = np.asarray(primitive_velocity_mps, dtype=np.float64).reshape(-1, 3)
        self.num_nodes = int(num_nodes)
        self.margin_m = float(margin_m)
        self.horizon_s = float(horizon_s)
        self.bounds_margin_m = float(bounds_margin_m)
        #: shielded decisions since construction: calls (UAV-steps) and replaced primitives
        self.n_decisions = 0
        self.n_replaced = 0

    @classmethod
    def from_config(cls, shield_cfg, obs_builder, primitive_velocity_mps, d_safe_m: float,
                    target_near_scale_m: float = 20.0) -> "SeparationShield":
        """From ``learner.shield`` and the env's observation builder."""
        return cls(obs_builder.slices, obs_builder.k, obs_builder.range_m, obs_builder.v_scale,
                   obs_builder.size_m, float(getattr(obs_builder, "target_near_scale", target_near_scale_m)),
                   primitive_velocity_mps, obs_builder.num_nodes,
                   margin_m=float(shield_cfg.margin_factor) * float(d_safe_m),
                   horizon_s=float(shield_cfg.horizon_s), bounds_margin_m=float(shield_cfg.bounds_margin_m))

    # ------------------------------------------------------------------ prediction
    def closest_approach_m(self, obs: np.ndarray) -> np.ndarray:
        """``(n, P)`` smallest predicted distance to any observed neighbour over the horizon [m]
        (``inf`` with no neighbour in range)."""
        n = obs.shape[0]
        vel = obs[:, self.own + 3:self.own + 6].astype(np.float64) * self.v_scale  # (n, 3)
        feat = obs[:, self.nb:self.nb + 7 * self.k].astype(np.float64).reshape(n, self.k, 7)
        present = feat[:, :, 6] > 0.5  # (n, K)
        r = feat[:, :, 0:3] * self.range_m  # (n, K, 3) neighbour relative to me
        v_nb = feat[:, :, 3:6] * self.v_scale + vel[:, None, :]  # (n, K, 3) neighbour's velocity
        # dv = v_nb - v_p expanded into dot products: (n, K, P) matmuls, no (n, P, K, 3) arrays
        vp = self.vel_p.T  # (3, P)
        r_dv = np.einsum("nkd,nkd->nk", r, v_nb)[:, :, None] - r @ vp  # r . dv
        dv2 = (np.einsum("nkd,nkd->nk", v_nb, v_nb)[:, :, None] - 2.0 * (v_nb @ vp)
               + np.einsum("dp,dp->p", vp, vp)[None, None, :])
        t_star = np.clip(-r_dv / np.maximum(dv2, 1e-12), 0.0, self.horizon_s)
        d2 = np.einsum("nkd,nkd->nk", r, r)[:, :, None] + t_star * (2.0 * r_dv + t_star * dv2)
        d = np.sqrt(np.maximum(d2, 0.0)).transpose(0, 2, 1)  # (n, P, K)
        return np.where(present[:, None, :], d, np.inf).min(axis=2)

    def inside_bounds(self, obs: np.ndarray) -> np.ndarray:
        """``(n, P)``: the position after ``horizon_s`` at v_p stays ``bounds_margin_m`` inside the airspace."""
        pos = (obs[:, self.own:self.own + 3].astype(np.float64) + 1.0) * (0.5 * self.size_m)
        after = pos[:, None, :] + self.vel_p[None, :, :] * self.horizon_s
        lo, hi = self.bounds_margin_m, self.size_m - self.bounds_margin_m
        return ((after >= lo) & (after <= hi[None, None, :])).all(axis=2)

    def _heading_right(self, obs: np.ndarray) -> np.ndarray:
        """``(n, 2)`` unit vector to the right of the horizontal heading to the target."""
        if self.target is not None:
            rel = obs[:, self.target:self.target + 2].astype(np.float64) * self.size_m[:2]
        elif self.target_near is not None:
            rel = obs[:, self.target_near:self.target_near + 2].astype(np.float64) * self.near_scale_m
        else:
            rel = np.zeros((obs.shape[0], 2))
        h = rel / np.maximum(np.linalg.norm(rel, axis=1, keepdims=True), 1e-9)
        return np.stack([h[:, 1], -h[:, 0]], axis=1)

    def allowed_actions(self, obs: np.ndarray) -> np.ndarray:
        """``(n, P * N)`` bool: the flat actions the shield lets through unchanged in ``obs (n, D)``
        (a row with none allowed allows all: the shield then flies its fallback, not a choice)."""
        allowed = (self.closest_approach_m(obs) >= self.margin_m) & self.inside_bounds(obs)
        allowed[~allowed.any(axis=1)] = True
        return np.repeat(allowed, self.num_nodes, axis=1)

    def allowed_actions_tensor(self, obs: th.Tensor) -> th.Tensor:
        """:meth:`allowed_actions` on a tensor ``(n, D)``, on its device (float64, the numpy
        form's formulas): the bootstrap of a learner on a GPU masks its batch without copying
        it to the host. ``(n, P * N)`` bool."""
        o = obs.detach().to(th.float64)
        n = o.shape[0]
        vp = th.as_tensor(self.vel_p, dtype=th.float64, device=o.device)  # (P, 3)
        vel = o[:, self.own + 3:self.own + 6] * self.v_scale
        feat = o[:, self.nb:self.nb + 7 * self.k].reshape(n, self.k, 7)
        present = feat[:, :, 6] > 0.5
        r = feat[:, :, 0:3] * self.range_m
        v_nb = feat[:, :, 3:6] * self.v_scale + vel[:, None, :]
        r_dv = (r * v_nb).sum(dim=2)[:, :, None] - r @ vp.T
        dv2 = (v_nb * v_nb).sum(dim=2)[:, :, None] - 2.0 * (v_nb @ vp.T) + (vp * vp).sum(dim=1)[None, None, :]
        t_star = th.clamp(-r_dv / th.clamp(dv2, min=1e-12), 0.0, self.horizon_s)
        d2 = (r * r).sum(dim=2)[:, :, None] + t_star * (2.0 * r_dv + t_star * dv2)
        d = th.sqrt(th.clamp(d2, min=0.0)).transpose(1, 2)  # (n, P, K)
        d_min = th.where(present[:, None, :], d, th.full_like(d, float("inf"))).amin(dim=2)  # K >= 1 (checked)
        size = th.as_tensor(self.size_m, dtype=th.float64, device=o.device)
        pos = (o[:, self.own:self.own + 3] + 1.0) * (0.5 * size)
        after = pos[:, None, :] + vp[None, :, :] * self.horizon_s
        inside = ((after >= self.bounds_margin_m) & (after <= size - self.bounds_margin_m)).all(dim=2)
        allowed = (d_min >= self.margin_m) & inside
        allowed = allowed | ~allowed.any(dim=1, keepdim=True)
        return allowed.repeat_interleave(self.num_nodes, dim=1)

    # ------------------------------------------------------------------ the shield
    def __call__(self, obs, actions) -> np.ndarray:
        obs = np.asarray(obs)
        single = obs.ndim == 1
        obs2 = obs.reshape(1, -1) if single else obs
        act = np.asarray(actions, dtype=np.int64).reshape(-1).copy()
        prim, node = act // self.num_nodes, act % self.num_nodes
        d_min = self.closest_approach_m(obs2)  # (n, P)
        allowed = (d_min >= self.margin_m) & self.inside_bounds(obs2)
        rows = np.arange(act.size)
        replace = ~allowed[rows, prim]
        self.n_decisions += int(act.size)
        if replace.any():
            v_req = self.vel_p[prim]  # (n, 3)
            u_req = v_req / np.maximum(np.linalg.norm(v_req, axis=1, keepdims=True), 1e-9)
            along = self.vel_p @ u_req.T  # (P, n): speed along the requested direction [m/s]
            right = (self.vel_p[None, :, :2] * self._heading_right(obs2)[:, None, :]).sum(axis=2)
            # most speed along the request; a sidestep to the right beats hovering (which can deadlock
            # two UAVs that wait for each other) and the mirror-image sidestep to the left
            pref = -along.T - 0.05 * right
            best = np.argmin(np.where(allowed, pref, np.inf), axis=1)
            # nothing allowed: the largest closest approach, inside the airspace if possible
            fallback = np.minimum(d_min, 1e9) - 1e12 * ~self.inside_bounds(obs2)
            best = np.where(allowed.any(axis=1), best, np.argmax(fallback, axis=1))
            prim = np.where(replace, best, prim)
            self.n_replaced += int(replace.sum())
        out = prim * self.num_nodes + node
        return out[0] if single else out

    @property
    def replaced_fraction(self) -> float:
        """Fraction of decisions whose primitive the shield replaced."""
        return self.n_replaced / max(self.n_decisions, 1)


class ShieldMixin:
    """Applies :attr:`shield` (a :class:`SeparationShield`, or None) to every action an SB3 DQN
    learner takes: the learner's ``predict`` (greedy and ε-greedy) ends with
    :meth:`apply_shield`, and so does the uniform warm-up before ``learning_starts``. The
    replay buffer stores the shielded action, i.e. the action the UAV flew."""

    shield: SeparationShield | None = None
    #: bootstrap only from actions the shield allows in s' (``learner.shield.shielded_target``)
    shielded_target: bool = True
    #: use the tensor form of the shield's mask on the CPU too (tests; off the CPU it always is)
    shield_on_device: bool = False

    def apply_shield(self, observation, action):
        """``action`` with unsafe primitives replaced (unchanged without a shield)."""
        return action if self.shield is None else self.shield(observation, action)

    def _sample_action(self, learning_starts: int, action_noise=None, n_envs: int = 1):
        action, buffer_action = super()._sample_action(learning_starts, action_noise, n_envs)
        if self.num_timesteps < learning_starts:  # the warm-up skips predict
            action = buffer_action = self.apply_shield(self._last_obs, action)
        return action, buffer_action

    def shielded_next_q(self, next_observations, next_q_select):
        """``next_q_select (B, A)`` with actions the shield would replace in s' set to -inf, so
        the bootstrap's argmax picks only actions the UAV can fly there (Alshiekh et al.'s
        shielded update); unchanged without a shield."""
        if self.shield is None or not self.shielded_target:
            return next_q_select
        return next_q_select.masked_fill(~self.shield_allowed(next_observations), float("-inf"))

    def shield_allowed(self, observations: th.Tensor) -> th.Tensor:
        """``(B, A)`` bool actions the shield lets through in a batch: the numpy form on the CPU
        (the numbers every CPU run so far used), the tensor form on another device (no copy
        of the batch to the host per gradient step), or with :attr:`shield_on_device`."""
        if observations.device.type == "cpu" and not self.shield_on_device:
            return th.as_tensor(self.shield.allowed_actions(observations.detach().cpu().numpy()))
        return self.shield.allowed_actions_tensor(observations)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "shield"]  # rebuilt from the config at load
