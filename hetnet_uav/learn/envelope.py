"""Envelope multi-objective Q-learning (Yang, Sun & Narasimhan, NeurIPS 2019,
"A Generalized Algorithm for Multi-Objective Reinforcement Learning and Policy Adaptation").

A preference-conditioned vector Q-network ``Q(s, w) in R^{|A| x K}`` (K = 3 objectives:
``[R_tran, WR, crash]``) trained with the *envelope* target

    y = r_vec + gamma_d (1 - d) Q_target(s', a*, w*),
    (a*, w*) = argmax over a' and w' in W of  w . Q(s', a', w'),

where W is the set of ``num_sample_weights`` preferences sampled for this update and
``w`` the preference the transition is paired with (every transition is paired with every
w in W). The loss is the homotopy ``(1 - lam) L_A + lam L_B`` of the vector loss
``L_A = mean ||y - Q(s, a, w)||^2`` (or its Huber form, ``vector_loss``) and the scalarized loss ``L_B = mean |w.y - w.Q(s, a, w)|``;
``lam`` is annealed linearly from ``homotopy_initial`` to ``homotopy_final`` over the first
``homotopy_fraction`` of training.

While training each VecEnv slot (UAV) acts greedily w.r.t. its own preference, drawn
uniformly on the simplex at the start of each of its flights; evaluation and
``predict`` use the configured ``eval_weights`` (the normalized Table I alpha).

Built on SB3's DQN machinery (epsilon schedule, target-network copy, logger, callbacks,
``.zip`` save/load) with its own policy (:class:`EnvelopePolicy`) and replay buffer
(:class:`MOReplayBuffer`, which stores ``info["reward_vector"]``).
"""

from __future__ import annotations

from typing import Any, NamedTuple, Sequence

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, create_mlp
from stable_baselines3.dqn.policies import DQNPolicy
from torch import nn
from torch.nn import functional as F

from .averaging import DeployedAverageMixin, DeployedNetPolicyMixin
from .exploration import CachedModeMixin, TargetSyncMixin, as_obs_batch, epsilon_greedy, replay_too_small
from .handover import TimeToTriggerMixin
from .shield import ShieldMixin


# ----------------------------------------------------------------------------- replay buffer
class MOReplayBufferSamples(NamedTuple):
    """SB3's ``ReplayBufferSamples`` plus ``reward_vectors (B, K)``."""

    observations: th.Tensor
    actions: th.Tensor
    next_observations: th.Tensor
    dones: th.Tensor
    rewards: th.Tensor
    reward_vectors: th.Tensor
    discounts: th.Tensor | None = None


class MOReplayBuffer(ReplayBuffer):
    """SB3 replay buffer that also stores the per-slot reward vector ``info[reward_key]`` ``(K,)``.

    :param reward_dim: K, number of objectives.
    :param reward_key: info key of the vector reward (SwarmVecEnv: ``"reward_vector"``).
    """

    def __init__(self, buffer_size: int, observation_space, action_space, device="auto", n_envs: int = 1,
                 optimize_memory_usage: bool = False, handle_timeout_termination: bool = True,
                 reward_dim: int = 3, reward_key: str = "reward_vector"):
        super().__init__(buffer_size, observation_space, action_space, device, n_envs=n_envs,
                         optimize_memory_usage=optimize_memory_usage,
                         handle_timeout_termination=handle_timeout_termination)
        self.reward_dim, self.reward_key = int(reward_dim), reward_key
        self.reward_vectors = np.zeros((self.buffer_size, self.n_envs, self.reward_dim), dtype=np.float32)

    def add(self, obs, next_obs, action, reward, done, infos: list[dict[str, Any]]) -> None:
        try:
            vec = np.stack([np.asarray(info[self.reward_key], dtype=np.float32) for info in infos])
        except KeyError as exc:
            raise KeyError(f"MOReplayBuffer: every info needs {self.reward_key!r} (the env's reward vector)") from exc
        if vec.shape != (self.n_envs, self.reward_dim):
            raise ValueError(f"MOReplayBuffer: {self.reward_key} has shape {vec.shape}, expected "
                             f"({self.n_envs}, {self.reward_dim})")
        self.reward_vectors[self.pos] = vec
        super().add(obs, next_obs, action, reward, done, infos)

    def _get_samples(self, batch_inds: np.ndarray, env=None) -> MOReplayBufferSamples:  # type: ignore[override]
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        if self.optimize_memory_usage:
            next_obs = self.observations[(batch_inds + 1) % self.buffer_size, env_indices, :]
        else:
            next_obs = self.next_observations[batch_inds, env_indices, :]
        data = (
            self._normalize_obs(self.observations[batch_inds, env_indices, :], env),
            self.actions[batch_inds, env_indices, :],
            self._normalize_obs(next_obs, env),
            (self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])).reshape(-1, 1),
            self._normalize_reward(self.rewards[batch_inds, env_indices].reshape(-1, 1), env),
            self.reward_vectors[batch_inds, env_indices, :],
        )
        return MOReplayBufferSamples(*tuple(map(self.to_torch, data)))


class MONStepReplayBuffer(MOReplayBuffer):
    """:class:`MOReplayBuffer` with n-step returns on both the scalar reward and the reward vector.

    SB3's ``NStepReplayBuffer`` logic per objective: the sums run up to the first done or
    truncation (inclusive), ``discounts (B, 1)`` is gamma^(steps summed) for the bootstrap and
    ``next_observations`` / ``dones`` are those of the last summed step. Storage is unchanged
    (the sums are taken at sampling time).

    :param n_steps: rewards summed per sample (1: the plain 1-step buffer).
    :param gamma: gamma_d.
    """

    def __init__(self, *args, n_steps: int = 3, gamma: float = 0.99, **kwargs):
        super().__init__(*args, **kwargs)
        if self.optimize_memory_usage:
            raise NotImplementedError("MONStepReplayBuffer does not support optimize_memory_usage=True")
        if n_steps < 1:
            raise ValueError(f"n_steps={n_steps} must be >= 1")
        self.n_steps, self.gamma = int(n_steps), float(gamma)

    def _get_samples(self, batch_inds: np.ndarray, env=None) -> MOReplayBufferSamples:  # type: ignore[override]
        env_indices = np.random.randint(0, self.n_envs, size=batch_inds.shape)
        # the newest row must not be continued into the oldest one (ring buffer): mark it truncated while sampling
        last = self.pos - 1
        saved = self.timeouts[last].copy()
        self.timeouts[last] = np.logical_or(saved, np.logical_not(self.dones[last]))
        steps = np.arange(self.n_steps)[None, :]
        idx = (batch_inds[:, None] + steps) % self.buffer_size  # (B, n)
        col = env_indices[:, None]
        ended = np.logical_or(self.dones[idx, col], self.timeouts[idx, col])  # (B, n)
        stop = np.where(ended.any(axis=1), ended.argmax(axis=1), self.n_steps - 1)  # last summed step
        mask = (steps <= stop[:, None]).astype(np.float32)  # (B, n)
        disc = (self.gamma ** steps).astype(np.float32) * mask
        returns = (self._normalize_reward(self.rewards[idx, col], env) * disc).sum(axis=1, keepdims=True)
        vec_returns = (self.reward_vectors[idx, col] * disc[:, :, None]).sum(axis=1)  # (B, K)
        bootstrap = (self.gamma ** mask.sum(axis=1, keepdims=True)).astype(np.float32)
        end = (batch_inds + stop) % self.buffer_size
        dones = (self.dones[end, env_indices] * (1 - self.timeouts[end, env_indices]))[:, None].astype(np.float32)
        self.timeouts[last] = saved
        data = (
            self._normalize_obs(self.observations[batch_inds, env_indices, :], env),
            self.actions[batch_inds, env_indices, :],
            self._normalize_obs(self.next_observations[end, env_indices, :], env),
            dones,
            returns,
            vec_returns,
            bootstrap,
        )
        return MOReplayBufferSamples(*tuple(map(self.to_torch, data)))


# ----------------------------------------------------------------------------- networks
class VectorQNetwork(BasePolicy):
    """``Q(s, w)``: MLP on ``[features(s), w]`` with output ``(B, |A|, K)``."""

    action_space: spaces.Discrete

    def __init__(self, observation_space, action_space: spaces.Discrete, features_extractor: BaseFeaturesExtractor,
                 features_dim: int, reward_dim: int = 3, net_arch: list[int] | None = None,
                 activation_fn: type[nn.Module] = nn.ReLU, normalize_images: bool = True):
        super().__init__(observation_space, action_space, features_extractor=features_extractor,
                         normalize_images=normalize_images)
        self.net_arch = list(net_arch) if net_arch is not None else [256, 256]
        self.activation_fn, self.features_dim, self.reward_dim = activation_fn, features_dim, int(reward_dim)
        self.n_actions = int(action_space.n)
        self.q_net = nn.Sequential(*create_mlp(features_dim + self.reward_dim, self.n_actions * self.reward_dim,
                                               self.net_arch, activation_fn))

    def forward(self, obs: th.Tensor, weights: th.Tensor) -> th.Tensor:  # type: ignore[override]
        """:param obs: ``(B, D)``; :param weights: ``(B, K)``; :return: ``(B, |A|, K)``."""
        x = th.cat([self.extract_features(obs, self.features_extractor), weights], dim=1)
        return self.q_net(x).view(-1, self.n_actions, self.reward_dim)

    def _predict(self, observation, deterministic: bool = True) -> th.Tensor:  # pragma: no cover - unused
        raise NotImplementedError("VectorQNetwork needs a preference; use EnvelopePolicy")

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(dict(net_arch=self.net_arch, features_dim=self.features_dim, reward_dim=self.reward_dim,
                         activation_fn=self.activation_fn, features_extractor=self.features_extractor))
        return data


class FactoredVectorQNetwork(VectorQNetwork):
    """``Q(s, w)[p * N + c] = V(s, w) + A_mot(s, w)[p] + A_tele(s, w)[c]``, each in ``R^K``.

    The vector form of the DDQN :class:`~.ddqn.FactoredQNetwork`: R_tran depends on the motion
    primitive p and WR on the node c, so one advantage per factor is learned from every
    transition instead of one per (p, c) pair. The scalarization is linear, so
    ``argmax_a w . Q(s, a, w)`` is the pair of per-factor argmaxes of ``w . A_mot`` and ``w . A_tele``.

    :param action_factors: ``(P, N)`` with ``P * N == action_space.n``.
    """

    def __init__(self, *args, action_factors: tuple[int, int], **kwargs):
        super().__init__(*args, **kwargs)
        p, n = (int(v) for v in action_factors)
        if p * n != self.n_actions:
            raise ValueError(f"action_factors {p} x {n} != action_space.n = {self.n_actions}")
        self.action_factors = (p, n)
        trunk = create_mlp(self.features_dim + self.reward_dim, 0, self.net_arch, self.activation_fn)
        last = self.net_arch[-1] if self.net_arch else self.features_dim + self.reward_dim
        self.q_net = nn.Sequential(*trunk, nn.Linear(last, (1 + p + n) * self.reward_dim))

    def heads(self, obs: th.Tensor, weights: th.Tensor) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """``V (B, 1, K)``, centred ``A_mot (B, P, K)`` and ``A_tele (B, N, K)``."""
        x = th.cat([self.extract_features(obs, self.features_extractor), weights], dim=1)
        out = self.q_net(x).view(-1, 1 + sum(self.action_factors), self.reward_dim)
        p, _ = self.action_factors
        v, a_mot, a_tele = out[:, :1], out[:, 1:1 + p], out[:, 1 + p:]
        return v, a_mot - a_mot.mean(dim=1, keepdim=True), a_tele - a_tele.mean(dim=1, keepdim=True)

    def forward(self, obs: th.Tensor, weights: th.Tensor) -> th.Tensor:  # type: ignore[override]
        """:return: ``(B, P * N, K)``."""
        v, a_mot, a_tele = self.heads(obs, weights)
        p, n = self.action_factors
        q = v[:, :, None, :] + a_mot[:, :, None, :] + a_tele[:, None, :, :]  # (B, P, N, K)
        return q.reshape(-1, p * n, self.reward_dim)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["action_factors"] = self.action_factors
        return data


class EnvelopePolicy(DeployedNetPolicyMixin, CachedModeMixin, DQNPolicy):
    """DQN policy whose two networks are :class:`VectorQNetwork`; acts greedily on ``w . Q(s, w)``.

    :param reward_dim: K objectives.
    :param eval_weights: the preference ``(K,)`` used by ``predict`` (default: uniform).
    """

    def __init__(self, observation_space, action_space, lr_schedule, reward_dim: int = 3,
                 eval_weights: Sequence[float] | None = None, action_factors=None, **kwargs):
        self.reward_dim = int(reward_dim)
        self.action_factors = tuple(int(v) for v in action_factors) if action_factors else None
        w = np.full(self.reward_dim, 1.0 / self.reward_dim) if eval_weights is None else np.asarray(eval_weights, float)
        self.eval_weights = check_simplex(w, "eval_weights").tolist()
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def make_q_net(self) -> VectorQNetwork:  # type: ignore[override]
        net_args = self._update_features_extractor(self.net_args, features_extractor=None)
        if self.action_factors is not None:
            return FactoredVectorQNetwork(reward_dim=self.reward_dim, action_factors=self.action_factors,
                                          **net_args).to(self.device)
        return VectorQNetwork(reward_dim=self.reward_dim, **net_args).to(self.device)

    def greedy_actions(self, obs: th.Tensor, weights: th.Tensor, serving: th.Tensor | None = None,
                       hysteresis: float = 0.0, net: nn.Module | None = None) -> th.Tensor:
        """``argmax_a w . Q(s, a, w)`` ``(B,)`` for ``obs (B, D)`` and ``weights (B, K)``.

        With the factored head, ``serving (B, 1)`` node indices and ``hysteresis = h > 0`` the node
        is chosen as DDQN's (an A3 event on the scalarized node advantage ``w . A_tele``): leave the
        serving node only for one better by more than h. ``net``: the network to act on (default
        the online ``q_net``; the deployed policy passes ``q_net_deploy``).
        """
        net = self.q_net if net is None else net
        if hysteresis > 0 and serving is not None and isinstance(net, FactoredVectorQNetwork):
            _, a_mot, a_tele = net.heads(obs, weights)
            mot = th.einsum("bpk,bk->bp", a_mot, weights)
            tele = th.einsum("bck,bk->bc", a_tele, weights)
            best = tele.argmax(dim=1, keepdim=True)
            gap = tele.gather(1, best) - tele.gather(1, serving)
            node = th.where(gap > hysteresis, best, serving)
            return (mot.argmax(dim=1, keepdim=True) * tele.shape[1] + node).squeeze(1)
        q = net(obs, weights)
        return th.einsum("bak,bk->ba", q, weights).argmax(dim=1)

    def _predict(self, obs, deterministic: bool = True) -> th.Tensor:
        w = th.as_tensor(self.eval_weights, dtype=th.float32, device=self.device).expand(obs.shape[0], -1)
        return self.greedy_actions(obs, w)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(dict(reward_dim=self.reward_dim, eval_weights=self.eval_weights,
                         action_factors=self.action_factors))
        return data


# ----------------------------------------------------------------------------- maths
def check_simplex(w: np.ndarray, name: str) -> np.ndarray:
    """Return ``w`` as float array if it lies on the simplex (>= 0, sums to 1), else raise."""
    w = np.asarray(w, dtype=np.float64)
    if w.ndim != 1 or np.any(w < 0) or not np.isclose(w.sum(), 1.0, atol=1e-6):
        raise ValueError(f"{name}={w.tolist()} must be non-negative and sum to 1 (a point of the simplex)")
    return w


def sample_simplex(rng: np.random.Generator, n: int, k: int) -> np.ndarray:
    """``n`` preferences ``(n, k)`` uniform on the (k-1)-simplex (Dirichlet(1, ..., 1))."""
    return rng.dirichlet(np.ones(k), size=n).astype(np.float32)


def envelope_target(
    reward_vectors: th.Tensor,
    dones: th.Tensor,
    gamma: float,
    weights: th.Tensor,
    next_q_select: th.Tensor,
    next_q_eval: th.Tensor,
    allowed: th.Tensor | None = None,
) -> th.Tensor:
    """The envelope TD target for each (transition, preference) pair.

    :param reward_vectors: ``(B, K)`` vector rewards.
    :param dones: ``(B, 1)`` 1.0 where terminated.
    :param gamma: gamma_d, a float or ``(B, 1)`` per-sample bootstrap discounts (n-step replay).
    :param weights: ``(J, K)`` the preferences w_j every transition is paired with.
    :param next_q_select: ``(B, I, A, K)`` ``Q(s'_b, a, w'_i)`` that picks ``(a*, w'*)`` per (b, j)
        (online network: Double-DQN style; pass the target network's values for the original).
    :param next_q_eval: ``(B, I, A, K)`` target-network values evaluated at the pick.
    :param allowed: optional ``(B, A)`` bool, the actions that may be picked in s'_b (the shield's).
    :return: ``(B, J, K)`` targets ``y_bj = r_b + gamma (1 - d_b) Q_eval(s'_b, a*, w'*)``.
    """
    b, i, a, k = next_q_select.shape
    scal = th.einsum("biak,jk->bjia", next_q_select, weights)
    if allowed is not None:
        scal = scal.masked_fill(~allowed[:, None, None, :], float("-inf"))
    scal = scal.reshape(b, weights.shape[0], i * a)
    best = scal.argmax(dim=2)  # (B, J) flat index over (w', a')
    flat_eval = next_q_eval.reshape(b, i * a, k)
    picked = th.gather(flat_eval, 1, best.unsqueeze(-1).expand(-1, -1, k))  # (B, J, K)
    if isinstance(gamma, th.Tensor):
        gamma = gamma.reshape(b, 1, 1)
    return reward_vectors.unsqueeze(1) + gamma * (1.0 - dones).unsqueeze(1) * picked


# ----------------------------------------------------------------------------- algorithm
class EnvelopeMORL(DeployedAverageMixin, TimeToTriggerMixin, ShieldMixin, TargetSyncMixin, DQN):
    """

    #: ``(greedy (n,), epsilon, n_actions) -> (n,)`` training-time exploration (``learn.factory``: HeldExploration)
    explore = staticmethod(epsilon_greedy)Envelope MORL with SB3's surface (``learn``, ``predict``, ``save``, ``load``, callbacks, logger).

    :param reward_dim: K objectives (3).
    :param eval_weights: preference ``(K,)`` on the simplex for ``predict`` / evaluation.
    :param num_sample_weights: N_w preferences sampled per update (pairs and envelope set).
    :param homotopy_initial, homotopy_final, homotopy_fraction: the lambda schedule of the
        homotopy loss, linear over that fraction of ``total_timesteps``.
    :param double_q: pick ``(a*, w*)`` with the online network (True) or the target one.
    :param vector_loss: ``"huber"`` (smooth-L1 per objective, as SB3's DQN) or ``"mse"``
        (Yang et al.'s squared norm) for L_A.
    :param include_eval_weights: make ``eval_weights`` one of the N_w preferences of every update
        (so Q(s, alpha) of the evaluated policy is trained directly, not only by generalization).
    :param train_preferences: ``"sample"`` (each UAV flight draws a preference, Yang et al.)
        or ``"fixed"`` (act with ``eval_weights`` while training too).
    :param n_steps: n-step returns of the reward vector (:class:`MONStepReplayBuffer`); 1: 1-step.
    Remaining arguments are SB3 DQN's.
    """

    policy_aliases = {"MlpPolicy": EnvelopePolicy}  # type: ignore[assignment]
    policy: EnvelopePolicy
    #: handover hysteresis on the scalarized node advantage (factored head only; 0: plain argmax)
    tele_hysteresis: float = 0.0
    #: ``(start, N)``: where the serving node's one-hot sits in the observation (set by learn.factory)
    serving_obs_slice: tuple[int, int] | None = None

    def __init__(self, policy, env, *, reward_dim: int = 3, eval_weights: Sequence[float] | None = None,
                 num_sample_weights: int = 4, homotopy_initial: float = 0.0, homotopy_final: float = 1.0,
                 homotopy_fraction: float = 0.5, double_q: bool = True, train_preferences: str = "sample",
                 vector_loss: str = "huber", include_eval_weights: bool = True, reward_key: str = "reward_vector", policy_kwargs: dict | None = None, _init_setup_model: bool = True,
                 **kwargs):
        if num_sample_weights < 1:
            raise ValueError(f"num_sample_weights={num_sample_weights} must be >= 1")
        if vector_loss not in ("huber", "mse"):
            raise ValueError(f"vector_loss={vector_loss!r}; allowed: 'huber', 'mse'")
        self.vector_loss = vector_loss
        self.include_eval_weights = bool(include_eval_weights)
        if train_preferences not in ("sample", "fixed"):
            raise ValueError(f"train_preferences={train_preferences!r}; allowed: 'sample', 'fixed'")
        for name, v in (("homotopy_initial", homotopy_initial), ("homotopy_final", homotopy_final),
                        ("homotopy_fraction", homotopy_fraction)):
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name}={v} must be in [0, 1]")
        self.reward_dim = int(reward_dim)
        self.num_sample_weights = int(num_sample_weights)
        self.homotopy_initial, self.homotopy_final = float(homotopy_initial), float(homotopy_final)
        self.homotopy_fraction = float(homotopy_fraction)
        self.homotopy_lambda = self.homotopy_initial
        self.double_q, self.train_preferences = bool(double_q), train_preferences
        policy_kwargs = dict(policy_kwargs or {})
        policy_kwargs.setdefault("reward_dim", self.reward_dim)
        if eval_weights is not None:
            policy_kwargs["eval_weights"] = list(map(float, eval_weights))
        kwargs.pop("replay_buffer_class", None)
        n_steps = int(kwargs.pop("n_steps", 1))
        rb_kwargs = dict(kwargs.pop("replay_buffer_kwargs", None) or {})
        rb_kwargs.update(reward_dim=self.reward_dim, reward_key=reward_key)
        rb_class = MOReplayBuffer
        if n_steps > 1:
            rb_class = MONStepReplayBuffer
            rb_kwargs.update(n_steps=n_steps, gamma=float(kwargs.get("gamma", 0.99)))
        super().__init__(policy, env, policy_kwargs=policy_kwargs, replay_buffer_class=rb_class,
                         replay_buffer_kwargs=rb_kwargs, _init_setup_model=False, **kwargs)
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        super()._setup_model()
        self._pref_rng = np.random.default_rng(self.seed)
        self._slot_weights = self._fresh_preferences(self.n_envs)

    # ------------------------------------------------------------------ acting
    def _fresh_preferences(self, n: int) -> np.ndarray:
        if self.train_preferences == "fixed":
            return np.tile(np.asarray(self.policy.eval_weights, np.float32), (n, 1))
        return sample_simplex(self._pref_rng, n, self.reward_dim)

    def set_eval_weights(self, weights: Sequence[float]) -> None:
        """Preference ``(K,)`` on the simplex used by :meth:`predict` (evaluation)."""
        self.policy.eval_weights = check_simplex(np.asarray(weights), "eval_weights").tolist()

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False,
                weights: np.ndarray | None = None):
        """Actions ``(n,)`` greedy on ``w . Q(s, w)``; ``weights (n, K)`` default: ``eval_weights``.

        With ``deterministic=False`` (training) on the online network, each slot exploring with
        probability ``exploration_rate``; with ``deterministic=True`` on the deployed average.
        """
        obs, single = as_obs_batch(observation, self.observation_space.shape[0])
        w = self.policy.eval_weights if weights is None else weights
        w_t = th.as_tensor(np.asarray(w, np.float32), device=self.device).reshape(-1, self.reward_dim)
        self.policy.set_training_mode(False)
        with th.no_grad():
            obs_t = th.as_tensor(obs, device=self.device)
            serving = None
            if self.tele_hysteresis > 0 and self.serving_obs_slice is not None:
                start, n = self.serving_obs_slice
                serving = obs_t[:, start:start + n].argmax(dim=1, keepdim=True)
            net = self.deployed_net() if deterministic else self.policy.q_net
            action = self.policy.greedy_actions(obs_t, w_t.expand(obs_t.shape[0], -1), serving,
                                                self.tele_hysteresis, net).cpu().numpy()
        if single:
            action = action[0]
        if deterministic:
            action = self.apply_time_to_trigger(observation, action)
        else:
            action = self.explore(action, self.exploration_rate, int(self.action_space.n))
        return self.apply_shield(observation, action), state

    def _sample_action(self, learning_starts: int, action_noise=None, n_envs: int = 1):
        if self.num_timesteps < learning_starts:
            action = self.apply_shield(self._last_obs, np.array([self.action_space.sample() for _ in range(n_envs)]))
        else:
            action, _ = self.predict(self._last_obs, deterministic=False, weights=self._slot_weights)
        return action, action

    def _store_transition(self, replay_buffer, buffer_action, new_obs, reward, dones, infos) -> None:
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
        done = np.asarray(dones, bool)
        if done.any():  # a UAV's flight ended: its next flight gets a new preference
            self._slot_weights[done] = self._fresh_preferences(int(done.sum()))

    # ------------------------------------------------------------------ learning
    def _update_homotopy(self) -> float:
        progress = 1.0 - self._current_progress_remaining
        frac = 1.0 if self.homotopy_fraction == 0.0 else min(1.0, progress / self.homotopy_fraction)
        self.homotopy_lambda = self.homotopy_initial + frac * (self.homotopy_final - self.homotopy_initial)
        return self.homotopy_lambda

    def update_preferences(self) -> np.ndarray:
        """The preferences W ``(N_w, K)`` of one update: uniform on the simplex, the first one
        replaced by ``eval_weights`` if ``include_eval_weights``."""
        w = sample_simplex(self._pref_rng, self.num_sample_weights, self.reward_dim)
        if self.include_eval_weights:
            w[0] = np.asarray(self.policy.eval_weights, dtype=np.float32)
        return w

    def compute_target(self, replay_data: MOReplayBufferSamples, weights: th.Tensor) -> th.Tensor:
        """Envelope targets ``(B, J, K)`` for a batch and preferences ``weights (J, K)`` (no gradient)."""
        obs = replay_data.next_observations
        b, n_w = obs.shape[0], weights.shape[0]
        obs_rep = obs.repeat_interleave(n_w, dim=0)  # (B*I, D), rows b*I + i
        w_rep = weights.repeat(b, 1)  # (B*I, K)
        with th.no_grad():
            q_eval = self.q_net_target(obs_rep, w_rep).view(b, n_w, -1, self.reward_dim)
            q_sel = self.q_net(obs_rep, w_rep).view(b, n_w, -1, self.reward_dim) if self.double_q else q_eval
            allowed = None
            if self.shield is not None and self.shielded_target:  # bootstrap only from actions the shield lets the UAV fly in s'
                allowed = self.shield_allowed(obs)
            discounts = getattr(replay_data, "discounts", None)
            discounts = self.gamma if discounts is None else discounts
            return envelope_target(replay_data.reward_vectors, replay_data.dones, discounts, weights, q_sel, q_eval,
                                   allowed)

    def loss(self, replay_data: MOReplayBufferSamples, weights: th.Tensor, lam: float):
        """Homotopy loss and its two parts ``(loss, L_A, L_B)`` for preferences ``weights (J, K)``."""
        b, n_w, k = replay_data.observations.shape[0], weights.shape[0], self.reward_dim
        target = self.compute_target(replay_data, weights).reshape(b * n_w, k)  # rows b*J + j
        obs_rep = replay_data.observations.repeat_interleave(n_w, dim=0)
        w_rep = weights.repeat(b, 1)
        act = replay_data.actions.long().repeat_interleave(n_w, dim=0)  # (B*J, 1)
        q = self.q_net(obs_rep, w_rep)  # (B*J, A, K)
        q_sa = th.gather(q, 1, act.unsqueeze(-1).expand(-1, 1, k)).squeeze(1)  # (B*J, K)
        if self.vector_loss == "huber":  # per objective, summed: robust to the -100 crash component
            loss_a = F.smooth_l1_loss(q_sa, target, reduction="none").sum(dim=1).mean()
        else:
            loss_a = ((target - q_sa) ** 2).sum(dim=1).mean()
        loss_b = (w_rep * (target - q_sa)).sum(dim=1).abs().mean()
        return (1.0 - lam) * loss_a + lam * loss_b, loss_a, loss_b

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        if replay_too_small(self):
            return
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        lam = self._update_homotopy()
        losses, la, lb = [], [], []
        for i in range(gradient_steps):
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            w = th.as_tensor(self.update_preferences(), device=self.device)
            loss, loss_a, loss_b = self.loss(replay_data, w, lam)
            self.policy.optimizer.zero_grad()
            loss.backward()
            th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()
            self._sync_target(self._n_updates + i + 1)
            self._update_deployed(self._n_updates + i + 1)
            losses.append(loss.item()), la.append(loss_a.item()), lb.append(loss_b.item())
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", float(np.mean(losses)))
        self.logger.record("train/loss_vector", float(np.mean(la)))
        self.logger.record("train/loss_scalar", float(np.mean(lb)))
        self.logger.record("train/homotopy_lambda", lam)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_pref_rng"]
