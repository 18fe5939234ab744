"""The device-resident replay buffers sample what SB3's numpy buffers sample (same data, same
seed), n-step returns included; the learner uses them end to end. CPU here; the CUDA test
skips without a GPU."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import NStepReplayBuffer, ReplayBuffer

from hetnet_uav.learn import device_buffer
from hetnet_uav.learn.device_buffer import DeviceNStepReplayBuffer, DeviceReplayBuffer

OBS_DIM, N_ACT, N_ENVS, ROWS = 5, 7, 3, 20
CUDA = pytest.mark.skipif(not th.cuda.is_available(), reason="no CUDA device")


def _spaces():
    return spaces.Box(-10.0, 10.0, (OBS_DIM,), np.float32), spaces.Discrete(N_ACT)


def _fill(buffers, steps: int, seed: int = 0):
    """The same random vector steps into every buffer; dones and timeouts in a few slots."""
    rng = np.random.default_rng(seed)
    for t in range(steps):
        obs = rng.normal(size=(N_ENVS, OBS_DIM)).astype(np.float32)
        nxt = rng.normal(size=(N_ENVS, OBS_DIM)).astype(np.float32)
        act = rng.integers(N_ACT, size=N_ENVS)
        rew = rng.normal(size=N_ENVS).astype(np.float32)
        done = rng.random(N_ENVS) < 0.25
        trunc = done & (rng.random(N_ENVS) < 0.5)  # half the ends are time limits
        infos = [{"TimeLimit.truncated": bool(x)} for x in trunc]
        for b in buffers:
            b.add(obs, nxt, act, rew, done, infos)


def _pair(n_steps: int, device="cpu", gamma=0.9):
    obs_space, act_space = _spaces()
    if n_steps > 1:
        ref = NStepReplayBuffer(ROWS * N_ENVS, obs_space, act_space, "cpu", n_envs=N_ENVS, n_steps=n_steps, gamma=gamma)
        dev = DeviceNStepReplayBuffer(ROWS * N_ENVS, obs_space, act_space, device, n_envs=N_ENVS,
                                      n_steps=n_steps, gamma=gamma)
    else:
        ref = ReplayBuffer(ROWS * N_ENVS, obs_space, act_space, "cpu", n_envs=N_ENVS)
        dev = DeviceReplayBuffer(ROWS * N_ENVS, obs_space, act_space, device, n_envs=N_ENVS)
    return ref, dev


def _assert_same_samples(ref, dev, batch=64, draws=5):
    for k in range(draws):
        np.random.seed(100 + k)
        a = ref.sample(batch)
        np.random.seed(100 + k)
        b = dev.sample(batch)
        assert b.observations.device == dev.device and b.observations.shape == (batch, OBS_DIM)
        assert b.actions.dtype == th.int64 and b.actions.shape == (batch, 1)
        assert b.rewards.shape == b.dones.shape == (batch, 1)
        th.testing.assert_close(b.observations.cpu(), a.observations)
        th.testing.assert_close(b.next_observations.cpu(), a.next_observations)
        assert th.equal(b.actions.cpu(), a.actions.long())
        assert th.equal(b.dones.cpu(), a.dones)
        th.testing.assert_close(b.rewards.cpu(), a.rewards, rtol=1e-6, atol=1e-6)
        if a.discounts is None:
            assert b.discounts is None
        else:
            th.testing.assert_close(b.discounts.cpu(), a.discounts, rtol=1e-6, atol=0.0)


@pytest.mark.parametrize("n_steps", [1, 3])
@pytest.mark.parametrize("steps", [7, ROWS, ROWS + 13])  # partly filled, just full, wrapped around
def test_samples_equal_sb3_buffers_on_the_same_data_and_seed(n_steps, steps):
    ref, dev = _pair(n_steps)
    _fill([ref, dev], steps)
    assert dev.pos == ref.pos and dev.full == ref.full and dev.size() == ref.size()
    np.testing.assert_array_equal(dev.observations.numpy(), ref.observations)
    np.testing.assert_array_equal(dev.actions.numpy(), ref.actions.astype(np.float32))
    np.testing.assert_array_equal(dev.timeouts.numpy(), ref.timeouts)
    _assert_same_samples(ref, dev)


def _one_env_buffer(rewards, dones, timeouts, n_steps=3, gamma=0.5):
    obs_space, act_space = _spaces()
    buf = DeviceNStepReplayBuffer(100, obs_space, act_space, "cpu", n_envs=1, n_steps=n_steps, gamma=gamma)
    for t, (r, d, tr) in enumerate(zip(rewards, dones, timeouts)):
        o = np.full((1, OBS_DIM), t, np.float32)
        buf.add(o, o + 0.5, np.array([t % N_ACT]), np.array([r], np.float32), np.array([d]),
                [{"TimeLimit.truncated": tr}])
    return buf


@pytest.mark.parametrize(
    "dones, timeouts, ret, discount, done, next_obs",
    [
        ((0, 0, 0, 0), (0, 0, 0, 0), 1 + 0.5 * 2 + 0.25 * 4, 0.125, 0.0, 2.5),  # full 3 steps
        ((0, 1, 0, 0), (0, 0, 0, 0), 1 + 0.5 * 2, 0.25, 1.0, 1.5),  # crash at the 2nd: no bootstrap
        ((0, 1, 0, 0), (0, 1, 0, 0), 1 + 0.5 * 2, 0.25, 0.0, 1.5),  # time limit at the 2nd: bootstrap
        ((1, 0, 0, 0), (0, 0, 0, 0), 1.0, 0.5, 1.0, 0.5),  # ends at once
    ],
)
def test_n_step_return_by_hand(dones, timeouts, ret, discount, done, next_obs):
    """Rewards 1, 2, 4, 8 from row 0, γ = 0.5: the sum stops at the first end (inclusive)."""
    buf = _one_env_buffer((1, 2, 4, 8), dones, timeouts)
    s = buf._get_samples(np.array([0]))
    assert s.rewards.item() == pytest.approx(ret) and s.discounts.item() == pytest.approx(discount)
    assert s.dones.item() == done and s.next_observations[0, 0].item() == next_obs
    assert s.observations[0, 0].item() == 0.0 and s.actions.item() == 0


def test_n_step_does_not_run_past_the_last_written_row():
    """Row 1 is the newest: a sample at row 0 stops there (SB3 marks it truncated), bootstrapping."""
    buf = _one_env_buffer((1, 2), (0, 0), (0, 0))
    s = buf._get_samples(np.array([0]))
    assert s.rewards.item() == pytest.approx(1 + 0.5 * 2) and s.discounts.item() == pytest.approx(0.25)
    assert s.dones.item() == 0.0 and s.next_observations[0, 0].item() == 1.5


def test_pickles_for_save_replay_buffer(tmp_path):
    import pickle

    ref, dev = _pair(3)
    _fill([ref, dev], ROWS + 3)
    back = pickle.loads(pickle.dumps(dev))
    assert back.observations.data_ptr() == back._storage.data_ptr()  # views rebound onto the storage
    _assert_same_samples(ref, back)


def _tiny_cfg(device: str):
    from hetnet_uav.config import compose

    return compose(["scenario.num_uavs=4", "scenario.num_tbs=1", "train.tensorboard=false", f"train.device={device}",
                    "learner.learning_starts=64", "learner.batch_size=32", "learner.buffer_size=4000"])


def _learn(cfg, uav_steps=600):
    from hetnet_uav.env.core import SwarmEnv
    from hetnet_uav.env.vec import SwarmVecEnv
    from hetnet_uav.learn.factory import make_learner

    vec = SwarmVecEnv(SwarmEnv(cfg))
    model = make_learner(cfg, vec)
    model.learn(uav_steps)
    return model, vec


def test_the_learner_trains_on_the_device_buffer_end_to_end(monkeypatch, tmp_path):
    """``make_learner`` on the CUDA code path, run on the CPU: n-step device buffer, updates
    happen, and a saved model loads back with the same buffer class."""
    from hetnet_uav.learn.factory import load_learner

    monkeypatch.setattr(device_buffer, "wants_device_buffer", lambda device: True)
    cfg = _tiny_cfg("cpu")
    model, vec = _learn(cfg)
    buf = model.replay_buffer
    assert type(buf) is DeviceNStepReplayBuffer and buf.n_steps == int(cfg.learner.n_steps) == 3
    assert buf.gamma == pytest.approx(float(cfg.learner.gamma)) and model.n_steps == 1  # SB3's own n-step off
    assert model._n_updates > 0 and buf.size() * buf.n_envs == model.num_timesteps >= 600
    assert bool((buf.observations[: buf.pos] != 0).any())
    model.save(tmp_path / "m.zip")
    back = load_learner(cfg, tmp_path / "m.zip", vec_env=vec)
    assert back.replay_buffer_class is DeviceNStepReplayBuffer
    vec.close()


def test_cpu_runs_keep_sb3s_buffer():
    from omegaconf import OmegaConf
    from stable_baselines3.common.buffers import NStepReplayBuffer as SB3NStep

    assert device_buffer.replay_buffer_kwargs(_tiny_cfg("cpu"), {"n_steps": 3, "gamma": 0.99}) == {}
    envelope_on_cuda = OmegaConf.create({"learner": {"name": "envelope"}, "train": {"device": "cuda"}})
    assert device_buffer.replay_buffer_kwargs(envelope_on_cuda, {"n_steps": 1, "gamma": 0.99}) == {}  # its own buffer
    ddqn_on_cuda = OmegaConf.create({"learner": {"name": "ddqn"}, "train": {"device": "cuda:1"}})
    kw = device_buffer.replay_buffer_kwargs(ddqn_on_cuda, {"n_steps": 3, "gamma": 0.99})
    assert kw == {"n_steps": 1, "replay_buffer_class": DeviceNStepReplayBuffer,
                  "replay_buffer_kwargs": {"n_steps": 3, "gamma": 0.99}}
    assert device_buffer.wants_device_buffer("auto") == th.cuda.is_available()
    model, vec = _learn(_tiny_cfg("cpu"), uav_steps=200)
    assert type(model.replay_buffer) is SB3NStep
    vec.close()


@CUDA
def test_cuda_buffer_matches_sb3_and_samples_without_syncs():
    ref, dev = _pair(3, device="cuda")
    _fill([ref, dev], ROWS + 13)
    assert dev._storage.is_cuda
    _assert_same_samples(ref, dev)
    th.cuda.synchronize()
    th.cuda.set_sync_debug_mode("error")  # a synchronizing call (a blocking copy, .item()) raises
    try:
        s = dev.sample(128)
        _fill([dev], 2)
    finally:
        th.cuda.set_sync_debug_mode("default")
    assert s.observations.is_cuda and s.discounts.is_cuda


@CUDA
def test_cuda_learner_end_to_end():
    import warnings

    model, vec = _learn(_tiny_cfg("cuda"), uav_steps=800)
    assert type(model.replay_buffer) is DeviceNStepReplayBuffer and model.replay_buffer._storage.is_cuda
    assert model._n_updates > 0 and next(model.q_net.parameters()).is_cuda
    counts = []
    for steps in (2, 8):  # syncs per train() call do not grow with its gradient steps
        th.cuda.synchronize()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            th.cuda.set_sync_debug_mode("warn")
            try:
                model.train(gradient_steps=steps, batch_size=32)
            finally:
                th.cuda.set_sync_debug_mode("default")
        counts.append(sum("synchroniz" in str(w.message) for w in caught))
    assert counts[0] == counts[1] <= 1, counts  # the one left: the mean loss logged per call
    vec.close()
