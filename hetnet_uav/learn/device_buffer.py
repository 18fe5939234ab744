"""Replay buffers whose storage lives on the torch device (``train.device=cuda``).

SB3's :class:`~stable_baselines3.common.buffers.ReplayBuffer` keeps numpy arrays on the host
and copies every sampled batch to the device (``to_torch``): with one shared network learning
from M UAV slots at a constant replay ratio, that is one host->device copy of
``batch x (2 obs_dim + 4)`` floats per gradient step, plus the n-step gather in numpy. Here the
transitions are stored once, on the device, in one packed tensor, and a batch is gathered there:

- ``add``: one host->device copy per *vector* step of the packed ``(M, 2 D + 4)`` row block
  (obs, next obs, action, reward, done, timeout) — unavoidable, the env runs on the host;
- ``sample``: the batch indices are drawn with ``np.random`` exactly as SB3 draws them
  (``batch_inds``, then ``env_indices``), so the same seed samples the same transitions; they
  go to the device as one ``(2, B)`` int64 copy (2 kB at B = 128); no device->host copy.

On CUDA both copies go through pinned memory with ``non_blocking=True``, so neither waits for
the queued gradient steps (a pageable copy would synchronize the stream). The one sync per
vector step that remains is acting: the greedy actions must reach the host env.

:class:`DeviceNStepReplayBuffer` computes SB3's n-step returns
(:class:`~stable_baselines3.common.buffers.NStepReplayBuffer`, ``learner.n_steps``) on the
device, with the same masks: the sum stops at the first done or timeout, the row just
written (``pos - 1``) counts as truncated unless done, and the bootstrap discount is
``gamma ** steps``. ``tests/test_learn_device_buffer.py`` checks both against SB3's buffers
on the same data and seed (``device="cpu"``; the CUDA test skips without a GPU).

Shapes: ``observations``/``next_observations`` ``(buffer_size, n_envs, D)``, ``actions``
``(buffer_size, n_envs, 1)`` (Discrete only), ``rewards``/``dones``/``timeouts``
``(buffer_size, n_envs)``; all float32 views of the packed storage on ``device``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import BaseBuffer, ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.utils import get_device


def wants_device_buffer(device: str | th.device) -> bool:
    """Use the device-resident buffer for this ``train.device``: on a CUDA device only (on the
    CPU, SB3's numpy buffer is as fast and its pickles stay plain numpy). ``auto`` as SB3 resolves it."""
    return (get_device(device) if str(device) == "auto" else th.device(device)).type == "cuda"


def replay_buffer_kwargs(cfg, kwargs: dict) -> dict:
    """Constructor arguments that put the replay buffer on ``cfg.train.device`` when it is CUDA
    (else ``{}``): ``replay_buffer_class`` and its ``replay_buffer_kwargs``, taking over SB3's
    ``n_steps`` (SB3 sets up n-step returns itself only for its own buffer class)."""
    if str(cfg.learner.name) != "ddqn" or not wants_device_buffer(str(cfg.train.device)):
        return {}
    n_steps = int(kwargs.get("n_steps", 1))
    out: dict[str, Any] = {"n_steps": 1}
    if n_steps > 1:
        out["replay_buffer_class"] = DeviceNStepReplayBuffer
        out["replay_buffer_kwargs"] = {"n_steps": n_steps, "gamma": float(kwargs["gamma"])}
    else:
        out["replay_buffer_class"] = DeviceReplayBuffer
    return out


class DeviceReplayBuffer(ReplayBuffer):
    """SB3's replay buffer API with its storage on ``device`` (module doc).

    Discrete actions and Box observations only (what the swarm's VecEnv has); no
    ``optimize_memory_usage`` and no VecNormalize.
    """

    def __init__(self, buffer_size: int, observation_space: spaces.Space, action_space: spaces.Space,
                 device: th.device | str = "auto", n_envs: int = 1, optimize_memory_usage: bool = False,
                 handle_timeout_termination: bool = True):
        BaseBuffer.__init__(self, buffer_size, observation_space, action_space, device, n_envs=n_envs)
        if not isinstance(action_space, spaces.Discrete) or not isinstance(observation_space, spaces.Box):
            raise NotImplementedError("DeviceReplayBuffer: Box observations and Discrete actions only")
        if optimize_memory_usage:
            raise NotImplementedError("DeviceReplayBuffer: optimize_memory_usage is not supported")
        self.buffer_size = max(buffer_size // n_envs, 1)  # vector steps, as SB3
        self.optimize_memory_usage = False
        self.handle_timeout_termination = handle_timeout_termination
        d = int(np.prod(self.obs_shape))
        self._obs_dim = d
        # packed row: [obs (D) | next obs (D) | action | reward | done | timeout]
        self._width = 2 * d + 4
        self._storage = th.zeros((self.buffer_size, self.n_envs, self._width), dtype=th.float32, device=self.device)
        self._host_row = np.zeros((self.n_envs, self._width), dtype=np.float32)  # staging, reused
        self._pinned = self.device.type == "cuda"
        self._bind_views()

    def _bind_views(self) -> None:
        d, st = self._obs_dim, self._storage
        self.observations = st[:, :, :d].view(self.buffer_size, self.n_envs, *self.obs_shape)
        self.next_observations = st[:, :, d:2 * d].view(self.buffer_size, self.n_envs, *self.obs_shape)
        self.actions = st[:, :, 2 * d:2 * d + 1]
        self.rewards = st[:, :, 2 * d + 1]
        self.dones = st[:, :, 2 * d + 2]
        self.timeouts = st[:, :, 2 * d + 3]

    def __getstate__(self) -> dict:  # pickled (save_replay_buffer) without the views
        state = self.__dict__.copy()
        for k in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
            state.pop(k, None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._bind_views()

    def add(self, obs: np.ndarray, next_obs: np.ndarray, action: np.ndarray, reward: np.ndarray,
            done: np.ndarray, infos: list[dict[str, Any]]) -> None:
        """One vector step ``(n_envs, …)`` -> one row block on the device (one host->device copy)."""
        d, row = self._obs_dim, self._host_row
        row[:, :d] = np.asarray(obs).reshape(self.n_envs, d)
        row[:, d:2 * d] = np.asarray(next_obs).reshape(self.n_envs, d)
        row[:, 2 * d] = np.asarray(action).reshape(self.n_envs)  # ints < 2^24 are exact in float32
        row[:, 2 * d + 1] = np.asarray(reward).reshape(self.n_envs)
        row[:, 2 * d + 2] = np.asarray(done).reshape(self.n_envs)
        if self.handle_timeout_termination:
            row[:, 2 * d + 3] = [info.get("TimeLimit.truncated", False) for info in infos]
        else:
            row[:, 2 * d + 3] = 0.0
        self._storage[self.pos].copy_(self._to_device(row), non_blocking=self._pinned)
        self.pos += 1
        if self.pos == self.buffer_size:
            self.full = True
            self.pos = 0

    def _to_device(self, a: np.ndarray) -> th.Tensor:
        """A host array on the device: through a fresh pinned block on CUDA (asynchronous, and the
        caching host allocator keeps the block until the copy is done), as a view on the CPU."""
        t = th.from_numpy(a)
        if self._pinned:
            return t.pin_memory().to(self.device, non_blocking=True)
        return t

    def _indices(self, batch_inds: np.ndarray) -> tuple[th.Tensor, th.Tensor]:
        """SB3's env-index draw after its row draw; both to the device in one copy."""
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        idx = self._to_device(np.stack([batch_inds, env_indices]).astype(np.int64))
        return idx[0], idx[1]

    def _get_samples(self, batch_inds: np.ndarray, env=None) -> ReplayBufferSamples:
        if env is not None:
            raise NotImplementedError("DeviceReplayBuffer: VecNormalize is not supported")
        rows, envs = self._indices(batch_inds)
        b = self._storage[rows, envs]  # (B, 2D + 4), gathered on the device
        d = self._obs_dim
        done = b[:, 2 * d + 2:2 * d + 3] * (1.0 - b[:, 2 * d + 3:2 * d + 4])  # timeouts are not terminal
        return ReplayBufferSamples(
            observations=b[:, :d].reshape(-1, *self.obs_shape),
            actions=b[:, 2 * d:2 * d + 1].long(),
            next_observations=b[:, d:2 * d].reshape(-1, *self.obs_shape),
            dones=done,
            rewards=b[:, 2 * d + 1:2 * d + 2],
        )


class DeviceNStepReplayBuffer(DeviceReplayBuffer):
    """:class:`DeviceReplayBuffer` with SB3's n-step returns computed on the device.

    :param n_steps: rewards summed per sample (``learner.n_steps``)
    :param gamma: discount γ_d
    """

    def __init__(self, *args, n_steps: int = 3, gamma: float = 0.99, **kwargs):
        super().__init__(*args, **kwargs)
        self.n_steps, self.gamma = int(n_steps), float(gamma)
        self._steps = th.arange(self.n_steps, device=self.device)
        self._reward_discounts = th.as_tensor(self.gamma ** np.arange(self.n_steps, dtype=np.float32),
                                              device=self.device).reshape(1, -1)
        self._gamma = th.tensor(self.gamma, dtype=th.float32, device=self.device)  # made once: no copy per sample

    def _get_samples(self, batch_inds: np.ndarray, env=None) -> ReplayBufferSamples:
        if env is not None:
            raise NotImplementedError("DeviceNStepReplayBuffer: VecNormalize is not supported")
        rows, envs = self._indices(batch_inds)
        d, n = self._obs_dim, self.n_steps
        seq = (rows[:, None] + self._steps[None, :]) % self.buffer_size  # (B, n)
        env_seq = envs[:, None].expand(-1, n)
        rewards = self.rewards[seq, env_seq]
        dones = self.dones[seq, env_seq] > 0.5
        timeouts = self.timeouts[seq, env_seq] > 0.5
        # the row written last may continue into a row not yet written: SB3 marks it truncated
        last_valid = (self.pos - 1) % self.buffer_size
        timeouts = timeouts | ((seq == last_valid) & ~dones)
        ended = dones | timeouts
        has_end = ended.any(dim=1)
        end_idx = th.where(has_end, ended.int().argmax(dim=1), th.full_like(rows, n - 1))
        mask = self._steps[None, :] <= end_idx[:, None]  # (B, n): 1 up to the first end, inclusive
        discounts = th.pow(self._gamma, mask.sum(dim=1, keepdim=True).float())
        returns = (rewards * self._reward_discounts * mask).sum(dim=1, keepdim=True)
        last = end_idx[:, None]
        final_done = dones.gather(1, last).float() * (1.0 - timeouts.gather(1, last).float())
        last_rows = (rows + end_idx) % self.buffer_size
        return ReplayBufferSamples(
            observations=self.observations[rows, envs],
            actions=self.actions[rows, envs].long(),
            next_observations=self.next_observations[last_rows, envs],
            dones=final_done,
            rewards=returns,
            discounts=discounts,
        )
