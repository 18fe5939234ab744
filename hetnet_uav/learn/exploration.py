"""Acting helpers shared by the learners: per-slot epsilon-greedy (plain or temporally extended),
cached train/eval mode, replay refill guard.

SB3's ``DQN.predict`` draws one coin for the whole batch, so with M UAV slots either all
UAVs explore at a step or none does. Here every slot draws its own coin with the same
epsilon (SB3's ``exploration_rate`` from its linear schedule).
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.utils import polyak_update


def epsilon_greedy(greedy: np.ndarray, epsilon: float, n_actions: int) -> np.ndarray:
    """Replace each entry of ``greedy`` ``(n,)`` by a uniform action with probability ``epsilon``.

    Uses ``np.random`` (seeded by SB3's ``set_random_seed``).
    """
    greedy = np.asarray(greedy).copy()
    if epsilon <= 0.0 or greedy.ndim == 0:
        if greedy.ndim == 0 and epsilon > 0.0 and np.random.rand() < epsilon:
            return np.array(np.random.randint(n_actions))
        return greedy
    explore = np.random.rand(greedy.shape[0]) < epsilon
    if explore.any():
        greedy[explore] = np.random.randint(n_actions, size=int(explore.sum()))
    return greedy


def zeta_durations(n: int, exponent: float, max_steps: int) -> np.ndarray:
    """``(n,)`` hold durations in ``[1, max_steps]`` steps with ``P(k) ∝ k^-exponent`` (a truncated
    zeta law; ``np.random``). With exponent 2 and 100 steps: mean 3.2 steps, 3 % of draws ≥ 20 steps."""
    k = np.arange(1, int(max_steps) + 1, dtype=np.float64)
    cdf = np.cumsum(k ** -float(exponent))
    return 1 + np.searchsorted(cdf / cdf[-1], np.random.rand(int(n)), side="right").clip(0, int(max_steps) - 1)


class HeldExploration:
    """Temporally extended epsilon-greedy ("εz-greedy", Dabney, Ostrovski & Barreto, ICLR 2021).

    A slot that is not exploring starts, with probability epsilon, an exploration: a uniform
    random action held for a duration drawn from :func:`zeta_durations`; otherwise it acts
    greedily. One-step random actions cannot show that a manoeuvre pays only when it is kept
    up: starting a climb from a hover costs ~10 steps of rotor energy (λ‖a_mot‖² ≈ 0.18 per step
    against 0.014 for level flight) before the progress it buys, so under plain epsilon-greedy
    a climb is a blip that costs and the greedy policy never climbs (docs/modeling/learn.md).

    :param max_steps: longest hold [control steps]; 1 is plain epsilon-greedy.
    :param exponent: of the zeta law (2: Dabney et al.'s default).
    """

    def __init__(self, max_steps: int, exponent: float = 2.0):
        if int(max_steps) < 1:
            raise ValueError(f"learner.exploration_hold_max_s gives {max_steps} steps; it must be >= 1 step")
        self.max_steps, self.exponent = int(max_steps), float(exponent)
        self.remaining = np.zeros(0, dtype=np.int64)  # steps left of each slot's held action
        self.held = np.zeros(0, dtype=np.int64)

    def __call__(self, greedy: np.ndarray, epsilon: float, n_actions: int) -> np.ndarray:
        """Actions ``(n,)`` for the greedy ones ``greedy (n,)`` (one slot per UAV)."""
        greedy = np.asarray(greedy)
        if greedy.ndim == 0 or self.max_steps == 1:
            return epsilon_greedy(greedy, epsilon, n_actions)
        n = greedy.shape[0]
        if self.remaining.shape[0] != n:
            self.remaining, self.held = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
        start = (self.remaining <= 0) & (np.random.rand(n) < epsilon)
        if start.any():
            k = int(start.sum())
            self.held[start] = np.random.randint(n_actions, size=k)
            self.remaining[start] = zeta_durations(k, self.exponent, self.max_steps)
        exploring = self.remaining > 0
        out = np.where(exploring, self.held, greedy)
        self.remaining[exploring] -= 1
        return out


class CachedModeMixin:
    """``set_training_mode`` that returns at once when the mode does not change.

    SB3 calls it on every ``predict`` and every ``train``; walking the module tree each time
    costs ~0.4 ms, as much as a 20-UAV env step.
    """

    def set_training_mode(self, mode: bool) -> None:
        if getattr(self, "_cached_mode", None) is mode:
            return
        super().set_training_mode(mode)  # type: ignore[misc]
        self._cached_mode = mode


def as_obs_batch(observation, obs_dim: int) -> tuple[np.ndarray, bool]:
    """``(n, obs_dim)`` float32 array and whether the input was one observation ``(obs_dim,)``."""
    obs = np.asarray(observation, dtype=np.float32)
    single = obs.ndim == 1
    return obs.reshape(-1, obs_dim), single


def replay_too_small(model) -> bool:
    """True while the replay buffer holds fewer UAV transitions than ``model.min_replay_transitions``
    (set on a resume without a saved buffer, so that training waits for a refill instead of
    fitting the first few transitions over and over)."""
    need = int(getattr(model, "min_replay_transitions", 0) or 0)
    if need <= 0:
        return False
    buf = model.replay_buffer
    if buf.size() * buf.n_envs >= need:
        model.min_replay_transitions = 0
        return False
    return True


class TargetSyncMixin:
    """Target network copied every ``target_update_interval`` *gradient steps*.

    SB3 counts the interval in environment transitions (``interval // n_envs`` vector
    steps), which with M UAV slots makes Table I's "500 steps" ~6 gradient steps at M = 20:
    hardly a target network. With ``target_update_unit = "gradient_steps"`` (the default set
    by ``learn.factory``) the copy follows the learner's own updates, independent of M and
    ``train_freq``; ``"uav_transitions"`` keeps SB3's convention.
    """

    target_update_unit = "gradient_steps"

    def _on_step(self) -> None:
        if self.target_update_unit != "gradient_steps":
            return super()._on_step()  # type: ignore[misc]
        self._n_calls += 1
        self.exploration_rate = self.exploration_schedule(self._current_progress_remaining)
        self.logger.record("rollout/exploration_rate", self.exploration_rate)

    def _sync_target(self, gradient_step: int) -> None:
        """Call after gradient step number ``gradient_step`` (1-based, over the whole run)."""
        if self.target_update_unit == "gradient_steps" and gradient_step % max(int(self.target_update_interval), 1) == 0:
            polyak_update(self.q_net.parameters(), self.q_net_target.parameters(), self.tau)
            polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)
