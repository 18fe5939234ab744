"""Double DQN on stable-baselines3 (paper Section IV-C; van Hasselt et al., AAAI 2016).

:class:`DoubleDQN` is SB3's :class:`~stable_baselines3.DQN` (policy, replay buffer,
epsilon-greedy schedule, logger, callbacks, ``save``/``load`` ``.zip``) with one change:
the TD target lets the *online* network choose the next action and the *target*
network evaluate it,

    y = r + gamma_d * (1 - d) * Q_target(s', argmax_a Q_online(s', a)),

instead of vanilla DQN's ``r + gamma_d (1 - d) max_a Q_target(s', a)``.

With a VecEnv of ``n_envs`` slots (one per UAV, parameter sharing) SB3 counts
``target_update_interval`` in *transitions* (``interval // n_envs`` vector steps), so Table
I's "500 steps" would be ~6 gradient steps at M = 20. By default the target network is
copied every 500 *gradient steps* instead (:class:`~.exploration.TargetSyncMixin`,
``learner.target_update_unit``; docs/modeling/learn.md).
"""

from __future__ import annotations

import numpy as np
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.torch_layers import create_mlp
from stable_baselines3.dqn.policies import DQNPolicy, QNetwork
from torch import nn
from torch.nn import functional as F

from .averaging import DeployedAverageMixin, DeployedNetPolicyMixin
from .exploration import CachedModeMixin, TargetSyncMixin, as_obs_batch, epsilon_greedy, replay_too_small
from .handover import TimeToTriggerMixin
from .shield import ShieldMixin


class FactoredQNetwork(QNetwork):
    """Q(s, p, c) = V(s) + A_mot(s, p) + A_tele(s, c), flattened to ``(B, P * N)`` (``a = p * N + c``).

    The reward is separable: R_tran depends on the motion primitive p, WR on the serving node
    c. A flat 35-way head must learn the node's small rate advantage (~0.1 per step against
    Q-values of ~100) again for every primitive, and its approximation error turns the node
    choice into noise (many needless handovers). Sharing one advantage per factor (action
    branching with a dueling sum, Tavakoli et al., AAAI 2018) learns each factor from every
    transition. Each advantage is centred on its mean; the argmax over the flat index is the
    pair of per-factor argmaxes, so SB3's greedy action and the Double-DQN target work unchanged.

    With ``motion_columns`` (``learner.motion_features``) those observation columns are hidden
    from the shared trunk and fed, beside the trunk's output, to a small motion branch that
    gives V and A_mot; A_tele sees only the trunk. A feature that matters for flying (the
    target sphere's edge) then cannot move the node choice (docs/modeling/learn.md).

    :param action_factors: ``(P, N)`` with ``P * N == action_space.n``.
    :param motion_columns: observation columns seen only by V and A_mot (empty: one shared head).
    :param motion_hidden: width of the motion branch's hidden layer (with ``motion_columns``).
    """

    def __init__(self, *args, action_factors: tuple[int, int], motion_columns: tuple[int, ...] = (),
                 motion_hidden: int = 64, **kwargs):
        super().__init__(*args, **kwargs)
        p, n = (int(v) for v in action_factors)
        if p * n != int(self.action_space.n):
            raise ValueError(f"action_factors {p} x {n} != action_space.n = {self.action_space.n}")
        self.action_factors = (p, n)
        self.motion_columns = tuple(int(c) for c in motion_columns)
        trunk = create_mlp(self.features_dim, 0, self.net_arch, self.activation_fn)  # hidden layers only
        last = self.net_arch[-1] if self.net_arch else self.features_dim
        if not self.motion_columns:
            self.q_net = nn.Sequential(*trunk, nn.Linear(last, 1 + p + n))
            return
        if min(self.motion_columns) < 0 or max(self.motion_columns) >= self.features_dim:
            raise ValueError(f"motion_columns {self.motion_columns} outside the observation (0..{self.features_dim - 1})")
        mask = th.ones(self.features_dim)
        mask[list(self.motion_columns)] = 0.0
        self.register_buffer("trunk_mask", mask)
        self.register_buffer("motion_index", th.tensor(self.motion_columns, dtype=th.long))
        self.q_net = nn.Sequential(*trunk)
        self.tele_head = nn.Linear(last, n)
        self.motion_head = nn.Sequential(nn.Linear(last + len(self.motion_columns), int(motion_hidden)),
                                         self.activation_fn(), nn.Linear(int(motion_hidden), 1 + p))

    def heads(self, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """``V (B, 1)``, centred ``A_mot (B, P)`` and ``A_tele (B, N)``."""
        x = self.extract_features(obs, self.features_extractor)
        p, _ = self.action_factors
        if not self.motion_columns:
            out = self.q_net(x)
            v, a_mot, a_tele = out[:, :1], out[:, 1:1 + p], out[:, 1 + p:]
        else:
            h = self.q_net(x * self.trunk_mask)
            vm = self.motion_head(th.cat([h, x.index_select(1, self.motion_index)], dim=1))
            v, a_mot, a_tele = vm[:, :1], vm[:, 1:], self.tele_head(h)
        return v, a_mot - a_mot.mean(dim=1, keepdim=True), a_tele - a_tele.mean(dim=1, keepdim=True)

    def forward(self, obs: th.Tensor) -> th.Tensor:
        """``(B, obs_dim) -> (B, P * N)`` Q-values."""
        v, a_mot, a_tele = self.heads(obs)
        p, n = self.action_factors
        return (v[:, :, None] + a_mot[:, :, None] + a_tele[:, None, :]).reshape(-1, p * n)


class DDQNPolicy(DeployedNetPolicyMixin, CachedModeMixin, DQNPolicy):
    """SB3's ``DQNPolicy`` (MLP Q-network + target network) with a cached training mode.

    :param action_factors: ``(P, N)``: use :class:`FactoredQNetwork` (``learner.q_head=factored``);
        None: SB3's flat MLP head.
    :param motion_columns: observation columns for the factored head's motion branch only.

    Beside SB3's ``q_net`` and ``q_net_target`` it holds ``q_net_deploy``, the running average
    of the online weights that the deployed greedy policy uses (``learn/averaging.py``).
    """

    def __init__(self, *args, action_factors=None, motion_columns=(), **kwargs):
        self.action_factors = tuple(int(v) for v in action_factors) if action_factors else None
        self.motion_columns = tuple(int(c) for c in (motion_columns or ()))
        super().__init__(*args, **kwargs)

    def make_q_net(self) -> QNetwork:
        if self.action_factors is None:
            return super().make_q_net()
        net_args = self._update_features_extractor(self.net_args, features_extractor=None)
        return FactoredQNetwork(**net_args, action_factors=self.action_factors,
                                motion_columns=self.motion_columns).to(self.device)

    def _get_constructor_parameters(self) -> dict:
        data = super()._get_constructor_parameters()
        data["action_factors"] = self.action_factors
        data["motion_columns"] = self.motion_columns
        return data


def double_dqn_target(
    rewards: th.Tensor,
    dones: th.Tensor,
    discounts: th.Tensor | float,
    next_q_online: th.Tensor,
    next_q_target: th.Tensor,
) -> th.Tensor:
    """The Double-DQN TD target.

    :param rewards: ``(B, 1)`` scalar rewards.
    :param dones: ``(B, 1)`` 1.0 where the episode terminated (not truncated).
    :param discounts: gamma_d, a float or ``(B, 1)`` tensor (n-step replay).
    :param next_q_online: ``(B, A)`` online-network Q(s', .), used only for the argmax.
    :param next_q_target: ``(B, A)`` target-network Q(s', .), evaluates the chosen action.
    :return: ``(B, 1)`` targets.
    """
    next_actions = next_q_online.argmax(dim=1, keepdim=True)
    next_q = th.gather(next_q_target, dim=1, index=next_actions)
    return rewards + (1.0 - dones) * discounts * next_q


class DoubleDQN(DeployedAverageMixin, TimeToTriggerMixin, ShieldMixin, TargetSyncMixin, DQN):
    """SB3 DQN with the Double-DQN target; every constructor argument is SB3's.

    One network is shared by all VecEnv slots (UAVs): each UAV transition goes into the
    same replay buffer.
    """

    policy_aliases = {"MlpPolicy": DDQNPolicy}  # type: ignore[assignment]
    #: handover hysteresis on the learned node advantage [Q units] (factored head only; 0: plain argmax)
    tele_hysteresis: float = 0.0
    #: ``(start, N)``: where the serving node's one-hot sits in the observation (set by learn.factory)
    serving_obs_slice: tuple[int, int] | None = None
    #: ``(column, alpha2_ref)``: with it the offset is ``h * alpha2 / alpha2_ref`` per UAV, i.e. fixed in
    #: units of the network objective when the edge tier changes alpha (``learner.tele_hysteresis_scale``)
    tele_hysteresis_alpha2: tuple[int, float] | None = None
    #: ``(greedy (n,), epsilon, n_actions) -> (n,)`` training-time exploration (``learn.factory``: HeldExploration)
    explore = staticmethod(epsilon_greedy)

    def greedy_actions(self, observation, deployed: bool = False) -> np.ndarray:
        """``argmax_a Q(s, a)`` for ``observation (n, D)`` or ``(D,)`` (fast path of SB3's predict), Q the
        online network or, with ``deployed``, the deployed average (:meth:`deployed_net`).

        With the factored head and ``tele_hysteresis = h > 0`` the node is chosen like a 3GPP A3
        event on the learned advantage: the UAV leaves its serving node c only for a node c' with
        ``A_tele(c') > A_tele(c) + h``; the primitive is ``argmax A_mot`` as before.
        """
        obs, single = as_obs_batch(observation, self.observation_space.shape[0])
        self.policy.set_training_mode(False)
        net = self.deployed_net() if deployed else self.q_net
        with th.no_grad():
            x = th.as_tensor(obs, device=self.device)
            if self.tele_hysteresis > 0 and self.serving_obs_slice is not None and hasattr(net, "heads"):
                _, a_mot, a_tele = net.heads(x)
                start, n = self.serving_obs_slice
                serving = x[:, start:start + n].argmax(dim=1, keepdim=True)
                best = a_tele.argmax(dim=1, keepdim=True)
                gap = a_tele.gather(1, best) - a_tele.gather(1, serving)
                h = self.tele_hysteresis
                if self.tele_hysteresis_alpha2 is not None:  # A_tele scales with alpha2: so does the offset
                    col, ref = self.tele_hysteresis_alpha2
                    h = h * x[:, col:col + 1] / ref
                node = th.where(gap > h, best, serving)
                action = (a_mot.argmax(dim=1, keepdim=True) * n + node).squeeze(1).cpu().numpy()
            else:
                action = net(x).argmax(dim=1).cpu().numpy()
        return action[0] if single else action

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False):
        """Greedy actions ``(n,)``; with ``deterministic=False`` (training) on the online network,
        each slot exploring with probability ``exploration_rate`` on its own (SB3 draws one coin
        per batch); with ``deterministic=True`` (the deployed policy) on the deployed average,
        node requests passing the time-to-trigger (if any). The separation shield (if any) comes last."""
        action = self.greedy_actions(observation, deployed=deterministic)
        if deterministic:
            action = self.apply_time_to_trigger(observation, action)
        else:
            action = self.explore(action, self.exploration_rate, int(self.action_space.n))
        return self.apply_shield(observation, action), state

    def compute_target(self, replay_data) -> th.Tensor:
        """Double-DQN target ``(B, 1)`` for a replay batch (no gradient)."""
        discounts = replay_data.discounts if getattr(replay_data, "discounts", None) is not None else self.gamma
        with th.no_grad():
            next_q_online = self.shielded_next_q(replay_data.next_observations, self.q_net(replay_data.next_observations))
            next_q_target = self.q_net_target(replay_data.next_observations)
            return double_dqn_target(replay_data.rewards, replay_data.dones, discounts, next_q_online, next_q_target)

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """``gradient_steps`` Huber-loss updates on replay batches (SB3's loop, Double-DQN target)."""
        if replay_too_small(self):
            return
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        losses = []
        for i in range(gradient_steps):
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            target_q_values = self.compute_target(replay_data)
            current_q_values = th.gather(self.q_net(replay_data.observations), dim=1, index=replay_data.actions.long())
            loss = F.smooth_l1_loss(current_q_values, target_q_values)
            losses.append(loss.detach())  # no device->host sync per gradient step (CUDA)
            self.policy.optimizer.zero_grad()
            loss.backward()
            th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()
            self._sync_target(self._n_updates + i + 1)
            self._update_deployed(self._n_updates + i + 1)
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", float(th.stack(losses).mean()))  # one sync per call
