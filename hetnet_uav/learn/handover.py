"""A3 time-to-trigger on a learned policy's node choice (``learner.tele_time_to_trigger_s``).

The references (``method=scripted``, ``hover_best_node``) hand over only after a candidate
node has beaten the serving one for ``time_to_trigger_s`` (0.2 s) without interruption, as
3GPP's A3 event does. :class:`TimeToTrigger` puts a learned policy on the same footing: the
node it requests is executed only once it has requested that same node for ``steps``
consecutive control steps; until then the UAV asks to stay on its serving node. The motion
primitive is untouched.

It filters the greedy (``deterministic=True``) actions only, i.e. the deployed policy:
training explores and learns node values without it. Measured on the ``train=paper`` policies
of seed 0, validation seeds 2000-2002, 0.2 s (docs/modeling/learn.md): DDQN 32.3 -> 32.2 Mbps,
0.0077 -> 0.0067 handovers per UAV-step (half of those removed are ping-pong); hier_llm
trained with ``breach``: 0.0181 -> 0.0112, of which ping-pong 0.0076 -> 0.0019.
"""

from __future__ import annotations

import numpy as np


class TimeToTrigger:
    """Per-UAV-slot time-to-trigger state.

    :param steps: K >= 1, consecutive control steps a node must be requested before the
        handover is executed (``round(tele_time_to_trigger_s / dt_s)``); K = 1 passes every
        request through.
    """

    def __init__(self, steps: int):
        if int(steps) < 1:
            raise ValueError(f"time-to-trigger steps={steps}; allowed: >= 1")
        self.steps = int(steps)
        self.reset()

    def reset(self) -> None:
        """Forget all pending requests (a new evaluation episode)."""
        self._candidate: np.ndarray | None = None  # (n,) node requested in a row, -1: none
        self._count: np.ndarray | None = None  # (n,) consecutive steps it was requested
        self._serving: np.ndarray | None = None  # (n,) serving node at the previous call

    def __call__(self, requested: np.ndarray, serving: np.ndarray) -> np.ndarray:
        """Node to request ``(n,)`` given the policy's ``requested (n,)`` and the ``serving (n,)`` node.

        A request that differs from the serving node starts (or continues) a count; it is
        passed on at the K-th consecutive step and otherwise replaced by ``serving``. The count
        restarts when the request changes, and is dropped when the serving node changes (a
        handover, a forced move, or a new flight in the slot).
        """
        requested = np.asarray(requested, dtype=np.int64)
        serving = np.asarray(serving, dtype=np.int64)
        if self.steps == 1:
            return requested
        if self._candidate is None or self._candidate.shape != requested.shape:
            self._candidate = np.full(requested.shape, -1, dtype=np.int64)
            self._count = np.zeros(requested.shape, dtype=np.int64)
            self._serving = serving.copy()
        candidate, count = self._candidate, self._count
        moved = serving != self._serving
        candidate[moved], count[moved] = -1, 0
        wants = requested != serving
        same = wants & (requested == candidate)
        count[same] += 1
        fresh = wants & ~same
        candidate[fresh], count[fresh] = requested[fresh], 1
        candidate[~wants], count[~wants] = -1, 0
        fire = wants & (count >= self.steps)
        candidate[fire], count[fire] = -1, 0  # executed: the serving node changes next step
        self._serving = serving.copy()
        return np.where(fire, requested, serving)


class TimeToTriggerMixin:
    """Applies :attr:`handover_trigger` (a :class:`TimeToTrigger`, or None) to a DQN-style
    learner's greedy actions ``primitive * N + node``; reads the serving node from the
    observation's one-hot at :attr:`serving_obs_slice`."""

    handover_trigger: TimeToTrigger | None = None
    serving_obs_slice: tuple[int, int] | None = None

    def apply_time_to_trigger(self, observation, action):
        """``action (n,)`` (or a scalar) with node requests held back until they trigger."""
        if self.handover_trigger is None or self.serving_obs_slice is None:
            return action
        obs = np.asarray(observation)
        single = obs.ndim == 1
        obs = obs.reshape(1, -1) if single else obs
        start, n = self.serving_obs_slice
        a = np.asarray(action, dtype=np.int64).reshape(-1)
        serving = obs[:, start:start + n].argmax(axis=1)
        node = self.handover_trigger(a % n, serving)
        out = (a // n) * n + node
        return out[0] if single else out

    def reset_acting_state(self) -> None:
        """Start a new evaluation episode (drops pending handover requests)."""
        if self.handover_trigger is not None:
            self.handover_trigger.reset()

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "handover_trigger"]  # rebuilt from the config at load
