"""TD targets of Double DQN and Envelope MORL on crafted batches, hand-computed here."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch as th
from torch import nn

from hetnet_uav.learn.ddqn import DoubleDQN
from hetnet_uav.learn.envelope import EnvelopeMORL, MOReplayBuffer
from hetnet_uav.learn.toy import ToyVecEnv

GAMMA = 0.9


def _linear_model(cls, **kw):
    model = cls("MlpPolicy", ToyVecEnv(2), gamma=GAMMA, learning_starts=0, buffer_size=100,
                policy_kwargs=dict(net_arch=[]), seed=0, **kw)
    return model


def _set_linear(net: nn.Module, weight: np.ndarray) -> None:
    lin = [m for m in net.modules() if isinstance(m, nn.Linear)]
    assert len(lin) == 1
    with th.no_grad():
        lin[0].weight.copy_(th.as_tensor(weight, dtype=th.float32))
        lin[0].bias.zero_()


def test_double_dqn_target_uses_online_argmax_and_target_value():
    model = _linear_model(DoubleDQN)
    # Q(s) = W s with s one-hot: column c of W is Q(e_c, .) over the 4 actions.
    w_online = np.array([[0.0, 4.0, 0.0], [2.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    w_target = np.array([[5.0, 7.0, 0.0], [3.0, 2.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    _set_linear(model.q_net, w_online)
    _set_linear(model.q_net_target, w_target)
    batch = SimpleNamespace(
        next_observations=th.tensor([[1.0, 0, 0], [0, 1.0, 0], [1.0, 0, 0]]),
        rewards=th.tensor([[1.0], [0.5], [2.0]]),
        dones=th.tensor([[0.0], [0.0], [1.0]]),
        discounts=None,
    )
    y = model.compute_target(batch).numpy().ravel()
    # Row 0: online argmax of [0, 2, 1, 0] is action 1 -> target value 3 (vanilla would take max 5).
    # Row 1: online [4, 1, 0, 0] -> action 0 -> target value 7 (vanilla: also 7).
    # Row 2: terminal -> r.
    expected = [1.0 + GAMMA * 3.0, 0.5 + GAMMA * 7.0, 2.0]
    vanilla = [1.0 + GAMMA * 5.0, 0.5 + GAMMA * 7.0, 2.0]
    np.testing.assert_allclose(y, expected, rtol=1e-6)
    assert abs(y[0] - vanilla[0]) > 1.0  # differs where the two networks disagree
    np.testing.assert_allclose(y[1:], vanilla[1:], rtol=1e-6)  # and agrees where they do not


def test_double_dqn_train_uses_the_double_target(monkeypatch):
    from stable_baselines3.common.logger import configure

    model = _linear_model(DoubleDQN)
    model.set_logger(configure(None, []))
    calls = []
    original = model.compute_target
    monkeypatch.setattr(model, "compute_target", lambda data: calls.append(1) or original(data))
    env = model.env
    obs = env.reset()
    for _ in range(5):
        a = np.zeros(2, int)
        nxt, r, d, infos = env.step(a)
        model.replay_buffer.add(obs, nxt, a, r, d, infos)
        obs = nxt
    model.train(gradient_steps=3, batch_size=4)
    assert len(calls) == 3


class _TableQ(nn.Module):
    """Q(s, a, w) that depends only on which of the crafted preferences w is (argmax of w)."""

    def __init__(self, table: np.ndarray):
        super().__init__()
        self.table = th.as_tensor(table, dtype=th.float32)  # (num_prefs, A, K)

    def forward(self, obs, weights):
        idx = weights.argmax(dim=1)
        return self.table[idx] + 0.0 * obs[:, :1, None]


def _hand_envelope(r, d, w_pair, prefs, q_sel, q_eval):
    """Loops written out: argmax over (w', a') of w . Q_sel(s', a', w'), evaluated by Q_eval."""
    best, pick = -np.inf, None
    for i in range(len(prefs)):
        for a in range(q_sel.shape[1]):
            v = float(np.dot(w_pair, q_sel[i, a]))
            if v > best:
                best, pick = v, (i, a)
    return r + GAMMA * (1.0 - d) * q_eval[pick[0], pick[1]]


def test_envelope_target_maximizes_over_actions_and_preferences():
    model = _linear_model(EnvelopeMORL, eval_weights=[0.6, 0.2, 0.2], double_q=True)
    prefs = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], dtype=np.float32)
    # online (selects): for w1, a0 = [1,0,0], a1 = 0; for w2, a0 = [0,1,0], a1 = [3,3,0] (4 actions, last two 0).
    q_sel = np.zeros((2, 4, 3))
    q_sel[0, 0] = [1, 0, 0]
    q_sel[1, 0] = [0, 1, 0]
    q_sel[1, 1] = [3, 3, 0]
    q_eval = np.arange(2 * 4 * 3, dtype=float).reshape(2, 4, 3) / 10.0  # target net: different numbers
    model.q_net, model.q_net_target = _TableQ(q_sel), _TableQ(q_eval)
    r = np.array([[0.5, -1.0, 0.0], [1.0, 0.0, -100.0]], dtype=np.float32)
    d = np.array([[0.0], [1.0]], dtype=np.float32)
    batch = SimpleNamespace(next_observations=th.zeros(2, 3), reward_vectors=th.as_tensor(r), dones=th.as_tensor(d))
    y = model.compute_target(batch, th.as_tensor(prefs)).numpy()  # (B, J, K)
    assert y.shape == (2, 2, 3)
    for b in range(2):
        for j in range(2):
            np.testing.assert_allclose(y[b, j], _hand_envelope(r[b], d[b, 0], prefs[j], prefs, q_sel, q_eval), rtol=1e-6)
    # For w = w1 the envelope picks (w2, a1) (w1 . [3,3,0] = 3 > 1): q_eval[1, 1];
    # a per-preference target (w' = w only) would have taken q_eval[0, 0].
    np.testing.assert_allclose(y[0, 0], r[0] + GAMMA * q_eval[1, 1], rtol=1e-6)
    assert not np.allclose(y[0, 0], r[0] + GAMMA * q_eval[0, 0])
    # Terminal transition: the target is the reward vector itself.
    np.testing.assert_allclose(y[1], np.stack([r[1], r[1]]), rtol=1e-6)


def test_envelope_target_without_double_q_selects_with_target_network():
    model = _linear_model(EnvelopeMORL, double_q=False)
    prefs = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], dtype=np.float32)
    q_sel = np.zeros((2, 4, 3))
    q_sel[1, 1] = [3, 3, 0]
    q_tgt = np.zeros((2, 4, 3))
    q_tgt[0, 2] = [2, 0, 0]  # the target network's own envelope choice for w1
    model.q_net, model.q_net_target = _TableQ(q_sel), _TableQ(q_tgt)
    r = np.zeros((1, 3), np.float32)
    batch = SimpleNamespace(next_observations=th.zeros(1, 3), reward_vectors=th.as_tensor(r), dones=th.zeros(1, 1))
    y = model.compute_target(batch, th.as_tensor(prefs)).numpy()
    np.testing.assert_allclose(y[0, 0], GAMMA * np.array([2.0, 0, 0]), rtol=1e-6)
    np.testing.assert_allclose(y[0, 0], _hand_envelope(r[0], 0.0, prefs[0], prefs, q_tgt, q_tgt), rtol=1e-6)


@pytest.mark.parametrize("vector_loss", ["mse", "huber"])
def test_envelope_homotopy_loss_parts(vector_loss):
    model = _linear_model(EnvelopeMORL, vector_loss=vector_loss)
    prefs = th.tensor([[0.5, 0.5, 0.0]])
    q_tab = np.zeros((1, 4, 3))
    q_tab[0, 1] = [1.0, 2.0, 0.0]

    class _Const(nn.Module):
        def forward(self, obs, weights):
            return th.as_tensor(q_tab[0], dtype=th.float32).expand(obs.shape[0], -1, -1)

    model.q_net = model.q_net_target = _Const()
    r = th.tensor([[1.0, 0.0, -1.0]])
    batch = SimpleNamespace(observations=th.zeros(1, 3), next_observations=th.zeros(1, 3), actions=th.tensor([[0]]),
                            reward_vectors=r, dones=th.zeros(1, 1))
    # Target: argmax over a of 0.5*q0 + 0.5*q1 -> a1 = [1,2,0]; y = r + gamma [1,2,0]; Q(s, a0) = 0.
    y = np.array([1.0 + GAMMA, 2.0 * GAMMA, -1.0])
    err = np.abs(y)
    huber = np.where(err < 1.0, 0.5 * err ** 2, err - 0.5)
    l_a = float(np.sum(y ** 2)) if vector_loss == "mse" else float(np.sum(huber))
    l_b = abs(float(np.dot([0.5, 0.5, 0.0], y)))
    for lam in (0.0, 0.3, 1.0):
        loss, la, lb = model.loss(batch, prefs, lam)
        assert la.item() == pytest.approx(l_a, rel=1e-5)
        assert lb.item() == pytest.approx(l_b, rel=1e-5)
        assert loss.item() == pytest.approx((1 - lam) * l_a + lam * l_b, rel=1e-5)


def test_envelope_replay_buffer_stores_reward_vectors():
    env = ToyVecEnv(3)
    buf = MOReplayBuffer(16, env.observation_space, env.action_space, n_envs=3)
    obs = env.reset()
    nxt, r, d, infos = env.step(np.array([3, 2, 0]))
    buf.add(obs, nxt, np.array([3, 2, 0]), r, d, infos)
    stored = buf.reward_vectors[0]
    np.testing.assert_allclose(stored, np.stack([i["reward_vector"] for i in infos]))
    # The scalar reward is weights . vector (the toy env's alpha), consistent with the stored vectors.
    np.testing.assert_allclose(buf.rewards[0], stored @ np.array([0.6, 0.2, 0.2]), rtol=1e-6)
    with pytest.raises(KeyError, match="reward_vector"):
        buf.add(obs, nxt, np.zeros(3, int), r, d, [{} for _ in range(3)])


def test_envelope_update_preferences_on_the_simplex_and_include_alpha():
    model = _linear_model(EnvelopeMORL, eval_weights=[0.6, 0.3, 0.1], num_sample_weights=5)
    for _ in range(20):
        w = model.update_preferences()
        assert w.shape == (5, 3) and (w >= 0).all()
        np.testing.assert_allclose(w.sum(axis=1), 1.0, rtol=1e-5)
        np.testing.assert_allclose(w[0], [0.6, 0.3, 0.1], rtol=1e-6)
    model.include_eval_weights = False
    firsts = np.stack([model.update_preferences()[0] for _ in range(200)])
    # Uniform on the simplex (Dirichlet(1,1,1)): each coordinate has mean 1/3.
    np.testing.assert_allclose(firsts.mean(axis=0), 1 / 3, atol=0.06)


@pytest.mark.parametrize("cls", [DoubleDQN, EnvelopeMORL])
def test_training_waits_for_a_refilled_buffer_after_resume(cls):
    from stable_baselines3.common.logger import configure

    model = _linear_model(cls)
    model.set_logger(configure(None, []))
    env = model.env
    obs = env.reset()
    for _ in range(3):  # 3 vector steps x 2 slots = 6 transitions
        a = np.zeros(2, int)
        nxt, r, d, infos = env.step(a)
        model.replay_buffer.add(obs, nxt, a, r, d, infos)
        obs = nxt
    before = [p.detach().clone() for p in model.q_net.parameters()]
    model.min_replay_transitions = 8
    model.train(gradient_steps=2, batch_size=4)
    assert all(th.equal(a, b) for a, b in zip(before, model.q_net.parameters()))  # skipped: 6 < 8
    nxt, r, d, infos = env.step(np.zeros(2, int))
    model.replay_buffer.add(obs, nxt, np.zeros(2, int), r, d, infos)  # now 8 transitions
    model.train(gradient_steps=2, batch_size=4)
    assert not all(th.equal(a, b) for a, b in zip(before, model.q_net.parameters()))
    assert model.min_replay_transitions == 0
