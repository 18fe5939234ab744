"""Envelope's n-step vector replay and factored vector head, against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import NStepReplayBuffer

from hetnet_uav.learn.envelope import EnvelopeMORL, FactoredVectorQNetwork, MONStepReplayBuffer
from hetnet_uav.learn.toy import ToyVecEnv

GAMMA = 0.9


def _filled(n_steps: int, dones_at=(3,), length: int = 8):
    """A one-slot buffer with rewards r_t = t + 1, reward vectors (t, -t, 1) and dones at ``dones_at``."""
    obs_space = spaces.Box(-np.inf, np.inf, (1,), np.float32)
    act_space = spaces.Discrete(2)
    buf = MONStepReplayBuffer(32, obs_space, act_space, n_envs=1, n_steps=n_steps, gamma=GAMMA)
    ref = NStepReplayBuffer(32, obs_space, act_space, n_envs=1, n_steps=n_steps, gamma=GAMMA)
    for t in range(length):
        done = np.array([t in dones_at])
        info = [{"reward_vector": np.array([t, -t, 1.0], np.float32)}]
        args = (np.array([[t]], np.float32), np.array([[t + 100]], np.float32), np.array([0]),
                np.array([t + 1.0], np.float32), done, info)
        buf.add(*args)
        ref.add(*args)
    return buf, ref


def test_n_step_vector_returns_by_hand():
    buf, _ = _filled(3)
    s = buf._get_samples(np.array([0, 2, 4]))
    # t=0: steps 0,1,2 (no done): vec = (0,0,1) + .9 (1,-1,1) + .81 (2,-2,1); bootstrap .9^3 from s'_2
    np.testing.assert_allclose(s.reward_vectors[0].numpy(), [0.9 + 1.62, -0.9 - 1.62, 1 + 0.9 + 0.81], rtol=1e-6)
    assert s.discounts[0].item() == pytest.approx(GAMMA ** 3)
    assert s.next_observations[0].item() == 102 and s.dones[0].item() == 0
    # t=2: steps 2,3 then the flight ends at 3: two rewards, terminal, next obs of step 3
    np.testing.assert_allclose(s.reward_vectors[1].numpy(), [2 + 0.9 * 3, -2 - 0.9 * 3, 1.9], rtol=1e-6)
    assert s.rewards[1].item() == pytest.approx(3 + 0.9 * 4)
    assert s.discounts[1].item() == pytest.approx(GAMMA ** 2)
    assert s.next_observations[1].item() == 103 and s.dones[1].item() == 1
    # t=4: steps 4,5,6, never across the newest row (7 is the last written; 4..6 are complete)
    np.testing.assert_allclose(s.reward_vectors[2].numpy(), [4 + 0.9 * 5 + 0.81 * 6, -(4 + 0.9 * 5 + 0.81 * 6), 2.71],
                               rtol=1e-6)


def test_n_step_scalar_part_matches_sb3():
    buf, ref = _filled(4, dones_at=(2, 5), length=10)
    inds = np.arange(9)
    np.random.seed(0)
    ours = buf._get_samples(inds)
    np.random.seed(0)
    theirs = ref._get_samples(inds)
    for name in ("rewards", "discounts", "dones", "next_observations", "observations"):
        np.testing.assert_allclose(getattr(ours, name).numpy(), getattr(theirs, name).numpy(), rtol=1e-6, err_msg=name)


def test_newest_row_is_not_continued_into_older_rows():
    buf, _ = _filled(3, dones_at=(), length=8)
    s = buf._get_samples(np.array([6, 7]))  # 7 is the newest row: its successors are not written yet
    assert s.discounts[0].item() == pytest.approx(GAMMA ** 2)  # steps 6, 7 only
    assert s.discounts[1].item() == pytest.approx(GAMMA)
    assert s.dones.sum().item() == 0  # truncated, not terminal: still bootstrapped


def _factored_net(p=3, n=2, k=3):
    obs_space = spaces.Box(-1, 1, (4,), np.float32)
    from stable_baselines3.common.torch_layers import FlattenExtractor

    return FactoredVectorQNetwork(obs_space, spaces.Discrete(p * n), FlattenExtractor(obs_space), 4, reward_dim=k,
                                  net_arch=[8], action_factors=(p, n))


def test_factored_vector_q_is_the_sum_of_its_heads():
    net = _factored_net()
    obs, w = th.randn(5, 4), th.softmax(th.randn(5, 3), dim=1)
    q = net(obs, w)
    v, a_mot, a_tele = net.heads(obs, w)
    assert q.shape == (5, 6, 3)
    for p in range(3):
        for c in range(2):
            th.testing.assert_close(q[:, p * 2 + c], v[:, 0] + a_mot[:, p] + a_tele[:, c])
    th.testing.assert_close(a_mot.mean(dim=1), th.zeros(5, 3), atol=1e-6, rtol=0)  # centred advantages
    # the scalarized argmax over the flat index is the pair of per-factor argmaxes
    flat = th.einsum("bak,bk->ba", q, w).argmax(dim=1)
    mot = th.einsum("bpk,bk->bp", a_mot, w).argmax(dim=1)
    tele = th.einsum("bck,bk->bc", a_tele, w).argmax(dim=1)
    assert th.equal(flat, mot * 2 + tele)


def test_envelope_node_hysteresis_keeps_the_serving_node():
    model = EnvelopeMORL("MlpPolicy", ToyVecEnv(2), gamma=GAMMA, learning_starts=0, buffer_size=100, seed=0,
                         policy_kwargs=dict(net_arch=[8], action_factors=(2, 2)), eval_weights=[0.5, 0.5, 0.0])
    net = model.policy.q_net

    def fake_heads(obs, weights):  # node 1 is better than node 0 by 0.3 (scalarized: 0.5 * 0.6 - 0.5 * 0)
        b = obs.shape[0]
        a_tele = th.tensor([[-0.3, 0.0, 0.0], [0.3, 0.0, 0.0]]).expand(b, -1, -1)
        a_mot = th.tensor([[0.0, 0.0, 0.0], [1.0, 1.0, 0.0]]).expand(b, -1, -1)
        return th.zeros(b, 1, 3), a_mot, a_tele

    net.heads = fake_heads
    net.forward = lambda obs, w: (fake_heads(obs, w)[1][:, :, None] + fake_heads(obs, w)[2][:, None]).reshape(-1, 4, 3)
    obs = th.zeros(2, model.observation_space.shape[0])
    w = th.tensor([[0.5, 0.5, 0.0]] * 2)
    serving = th.tensor([[0], [1]])
    # gap 0.3: h = 0.2 hands over from node 0 to node 1; h = 0.5 stays on node 0
    assert model.policy.greedy_actions(obs, w, serving, 0.2).tolist() == [3, 3]
    assert model.policy.greedy_actions(obs, w, serving, 0.5).tolist() == [2, 3]
    assert model.policy.greedy_actions(obs, w).tolist() == [3, 3]


def test_ddqn_node_hysteresis_scales_with_alpha2_when_asked():
    """DDQN's A3-like offset h on A_tele: in Q units by default; with ``tele_hysteresis_scale=alpha2``
    it is ``h * alpha2 / alpha2_ref`` per UAV, since A_tele is alpha2 times the network advantage."""
    from hetnet_uav.learn.ddqn import DoubleDQN

    model = DoubleDQN("MlpPolicy", ToyVecEnv(2), learning_starts=0, buffer_size=100, seed=0,
                      policy_kwargs=dict(net_arch=[8], action_factors=(2, 2)))

    def fake_heads(obs):  # node 1 ahead of node 0 by 0.3 [Q units]; primitive 1 best
        b = obs.shape[0]
        return th.zeros(b, 1), th.tensor([[0.0, 1.0]]).expand(b, -1), th.tensor([[0.0, 0.3]]).expand(b, -1)

    model.q_net.heads = fake_heads
    model.tele_hysteresis = 0.2
    model.serving_obs_slice = (0, 2)  # o[0:2]: serving one-hot (both UAVs on node 0); o[2]: alpha2
    obs = np.array([[1.0, 0.0, 0.1], [1.0, 0.0, 0.25]], np.float32)
    # Q units: gap 0.3 > 0.2 for both -> node 1 (action 1 * 2 + 1 = 3)
    assert model.greedy_actions(obs).tolist() == [3, 3]
    # alpha2 scale with alpha2_ref = 0.1: h = 0.2 (UAV 0) hands over; h = 0.2 * 2.5 = 0.5 (UAV 1) stays
    model.tele_hysteresis_alpha2 = (2, 0.1)
    assert model.greedy_actions(obs).tolist() == [3, 2]


def test_alpha2_hysteresis_scale_is_read_from_the_config():
    from hetnet_uav.config import compose
    from hetnet_uav.learn.ddqn import DoubleDQN
    from hetnet_uav.learn.factory import configure_acting

    model = DoubleDQN("MlpPolicy", ToyVecEnv(1), learning_starts=0, buffer_size=100, seed=0)
    configure_acting(model, compose(["method=hier_llm", "learner.tele_hysteresis_scale=alpha2"]))
    col, ref = model.tele_hysteresis_alpha2
    assert ref == pytest.approx(0.1 / 1.3)  # Table I's alpha (1, 0.1, 0.2) normalized
    configure_acting(model, compose(["method=hier_llm"]))  # default q: Q units
    assert getattr(model, "tele_hysteresis_alpha2") is None
    with pytest.raises(ValueError, match="env.observation.weights"):
        configure_acting(model, compose(["method=hier_llm", "learner.tele_hysteresis_scale=alpha2",
                                         "env.observation.weights=false"]))
