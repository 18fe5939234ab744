"""The deployed network: a running average of the online Q-network's weights.

One snapshot of a DQN's online network keeps its own wrong rankings of small action gaps (a UAV
that hovers short of its target leaves its observation unchanged, so it stays), and the greedy
policies of successive snapshots differ a lot (docs/modeling/learn.md, "The deployed policy").

So every learner keeps beside its online network ``q_net`` a third network ``q_net_deploy``
whose weights follow an exponential moving average of the online weights, one update after
every gradient step,

    θ_deploy <- θ_deploy + max(1 / τ, 1 / n) (θ_online - θ_deploy),

n the gradient steps so far (a plain running mean until n = τ, so that the average does not
start from the random initial weights) and τ = ``learner.deploy_average_uav_steps`` / ``uav_transitions_per_gradient_step``
gradient steps. Training acts (ε-greedy) and bootstraps with the online and target networks as
before; the *deployed* greedy policy (``predict(deterministic=True)``: evaluation, checkpoints,
``uav-hier eval``) uses ``q_net_deploy``. The same for every learner (Polyak averaging of the
iterates: Polyak & Juditsky 1992; as the averaged weights of SWA, Izmailov et al. 2018).
"""

from __future__ import annotations

import torch as th


def running_average_rate(n_updates: int, horizon_steps: float) -> float:
    """The averaging weight of gradient step ``n_updates`` (1-based): ``max(1 / τ, 1 / n)``."""
    return max(1.0 / float(horizon_steps), 1.0 / max(int(n_updates), 1))


class DeployedNetPolicyMixin:
    """Policy mixin: ``q_net_deploy``, a copy of ``q_net`` outside the optimizer, saved with the policy.

    A policy saved before the deployed network existed loads with ``q_net_deploy = q_net``.
    """

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)  # type: ignore[misc]
        self.q_net_deploy = self.make_q_net()  # type: ignore[attr-defined]
        self.q_net_deploy.load_state_dict(self.q_net.state_dict())  # type: ignore[attr-defined]
        self.q_net_deploy.set_training_mode(False)
        self.q_net_deploy.requires_grad_(False)

    def load_state_dict(self, state_dict, strict: bool = True, **kwargs):
        state = dict(state_dict)
        if not any(k.startswith("q_net_deploy.") for k in state):  # an older model.zip: deploy = online
            state.update({"q_net_deploy." + k[len("q_net."):]: v for k, v in state_dict.items()
                          if k.startswith("q_net.")})
        return super().load_state_dict(state, strict=strict, **kwargs)  # type: ignore[misc]


class DeployedAverageMixin:
    """Algorithm mixin: update ``policy.q_net_deploy`` after each gradient step.

    :ivar deploy_average_steps: τ in gradient steps (0: the deployed network is the online one).
    """

    deploy_average_steps: float = 0.0

    def deployed_net(self):
        """The network of the deployed greedy policy: the average (τ > 0) or the online network."""
        if self.deploy_average_steps > 0 and hasattr(self.policy, "q_net_deploy"):  # type: ignore[attr-defined]
            return self.policy.q_net_deploy  # type: ignore[attr-defined]
        return self.policy.q_net  # type: ignore[attr-defined]

    def _update_deployed(self, gradient_step: int) -> None:
        """Call after gradient step number ``gradient_step`` (1-based, over the whole run)."""
        if self.deploy_average_steps <= 0 or not hasattr(self.policy, "q_net_deploy"):  # type: ignore[attr-defined]
            return
        rate = running_average_rate(gradient_step, self.deploy_average_steps)
        with th.no_grad():
            avg = list(self.policy.q_net_deploy.parameters())  # type: ignore[attr-defined]
            online = list(self.policy.q_net.parameters())  # type: ignore[attr-defined]
            th._foreach_lerp_(avg, online, rate)
