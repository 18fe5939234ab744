"""The deployed network is the running average of the online weights (learn/averaging.py)."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th

from hetnet_uav.config import compose
from hetnet_uav.env.core import SwarmEnv
from hetnet_uav.env.vec import SwarmVecEnv
from hetnet_uav.learn.averaging import running_average_rate
from hetnet_uav.learn.factory import deploy_average_steps, load_learner, make_learner

OV = ["scenario.num_uavs=4", "scenario.num_tbs=2", "scenario.t_max_s=2", "scenario.min_mission_distance_m=10",
      "scenario.max_mission_distance_m=30", "learner.learning_starts=100", "learner.batch_size=32",
      "learner.net_arch=[32,32]", "learner.buffer_size=2000", "train.tensorboard=false"]


def _flat(net) -> th.Tensor:
    return th.cat([p.detach().reshape(-1) for p in net.parameters()])


def test_rate_is_a_running_mean_then_an_ema():
    assert running_average_rate(1, 100) == 1.0  # the first step copies the online weights
    assert running_average_rate(4, 100) == pytest.approx(0.25)
    assert running_average_rate(100, 100) == pytest.approx(0.01)
    assert running_average_rate(5000, 100) == pytest.approx(0.01)
    # with rate 1/n the average after n updates is the plain mean of the n online weights
    avg, values = 0.0, [3.0, -1.0, 7.0, 2.0]
    for n, v in enumerate(values, start=1):
        avg += running_average_rate(n, 1000) * (v - avg)
    assert avg == pytest.approx(np.mean(values))


def test_horizon_in_gradient_steps_from_uav_transitions():
    cfg = compose(["method=ddqn"])
    assert cfg.learner.deploy_average_uav_steps == 250000
    assert deploy_average_steps(cfg) == pytest.approx(250000 / 20)  # 20 UAV transitions per gradient step
    assert deploy_average_steps(compose(["learner.deploy_average_uav_steps=0"])) == 0.0


@pytest.mark.parametrize("method", ["ddqn", "envelope"])
def test_deployed_net_tracks_the_average_of_the_online_weights(tmp_path, method):
    """Replaying the online weights after each gradient step through the EMA rule by hand gives the
    deployed weights; the deployed policy acts on them, training on the online network."""
    cfg = compose(OV + [f"method={method}", "learner.deploy_average_uav_steps=200", "learner.uav_transitions_per_gradient_step=20"])
    vec = SwarmVecEnv(SwarmEnv(cfg))
    model = make_learner(cfg, vec, run_dir=tmp_path)
    assert model.deploy_average_steps == pytest.approx(10.0)
    seen: list[th.Tensor] = []
    sync = model._sync_target

    def record(step):  # called after each optimizer step, before the deployed update
        sync(step)
        seen.append(_flat(model.policy.q_net).clone())

    model._sync_target = record
    model.learn(600)
    assert len(seen) > 20  # more steps than tau: the EMA phase is exercised
    expect = seen[0].clone()
    for n, w in enumerate(seen[1:], start=2):
        expect += running_average_rate(n, 10.0) * (w - expect)
    deployed = _flat(model.policy.q_net_deploy)
    th.testing.assert_close(deployed, expect, rtol=1e-4, atol=1e-5)
    assert not th.allclose(deployed, _flat(model.policy.q_net))  # the average lags the online weights
    assert all(not p.requires_grad for p in model.policy.q_net_deploy.parameters())

    # deterministic predict acts on the deployed net: make the two nets disagree and check which acts
    obs = vec.reset()
    with th.no_grad():
        for p in model.policy.q_net_deploy.parameters():
            p.mul_(0.0)
    model.tele_hysteresis, model.handover_trigger = 0.0, None
    deployed_actions = model.predict(obs, deterministic=True)[0]
    np.testing.assert_array_equal(deployed_actions, np.zeros_like(deployed_actions))  # all-zero Q: argmax 0
    model.deploy_average_steps = 0.0  # off: the deployed policy is the online network's greedy one
    with th.no_grad():
        q = model.policy.q_net(th.as_tensor(obs), *([th.as_tensor(np.tile(model.policy.eval_weights, (len(obs), 1)),
                                                                   dtype=th.float32)] if method == "envelope" else []))
        if method == "envelope":
            q = th.einsum("bak,bk->ba", q, th.as_tensor(np.tile(model.policy.eval_weights, (len(obs), 1)), dtype=th.float32))
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], q.argmax(dim=1).numpy())


def test_deployed_net_saved_and_old_models_load(tmp_path):
    cfg = compose(OV + ["method=ddqn", "learner.deploy_average_uav_steps=200"])
    vec = SwarmVecEnv(SwarmEnv(cfg))
    model = make_learner(cfg, vec, run_dir=tmp_path)
    model.learn(400)
    model.save(tmp_path / "m.zip")
    loaded = load_learner(cfg, tmp_path / "m.zip")
    th.testing.assert_close(_flat(loaded.policy.q_net_deploy), _flat(model.policy.q_net_deploy))
    # a policy state without q_net_deploy (a model.zip from before it existed) loads with deploy = online
    state = {k: v for k, v in model.policy.state_dict().items() if not k.startswith("q_net_deploy.")}
    loaded.policy.load_state_dict(state)
    th.testing.assert_close(_flat(loaded.policy.q_net_deploy), _flat(model.policy.q_net))


# ---------------------------------------------------------------- temporally extended exploration
def test_zeta_durations_follow_the_truncated_power_law():
    from hetnet_uav.learn.exploration import zeta_durations

    np.random.seed(0)
    k = zeta_durations(200_000, 2.0, 100)
    assert k.min() == 1 and k.max() <= 100
    z = np.sum(np.arange(1, 101, dtype=float) ** -2.0)  # normalizer of P(k) = k^-2 / z
    assert np.mean(k == 1) == pytest.approx(1.0 / z, abs=0.005)  # 0.608
    assert np.mean(k == 2) == pytest.approx(0.25 / z, abs=0.005)  # 0.152
    assert k.mean() == pytest.approx(np.sum(np.arange(1, 101) ** -1.0) / z, rel=0.03)  # H_100 / z = 3.18


def test_held_exploration_holds_each_random_action_for_its_drawn_duration():
    from hetnet_uav.learn.exploration import HeldExploration

    np.random.seed(1)
    explore = HeldExploration(max_steps=40)
    greedy = np.full(500, -1)  # an action id the random draws never give: marks greedy steps
    trace = np.stack([explore(greedy, 0.05, 35) for _ in range(4000)])  # (T, n)
    exploring = trace >= 0
    frac = exploring.mean()
    z = np.sum(np.arange(1, 41, dtype=float) ** -2.0)
    mean_k = np.sum(np.arange(1, 41) ** -1.0) / z  # 2.61
    # a slot starts an exploration with probability eps on each greedy step: fraction eps k / (1 + eps k)
    assert frac == pytest.approx(0.05 * mean_k / (1 + 0.05 * mean_k), rel=0.05)
    # within a run of exploring steps the action does not change unless a new run starts right after
    same = (trace[1:] == trace[:-1]) | ~exploring[1:] | ~exploring[:-1]
    assert same.mean() > 0.99
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, exploring[:, 0].astype(int), 0]) != 0))[::2]
    assert runs.max() > 10  # long holds happen (P(k >= 11) ~ 6 %)
    # one step is plain epsilon-greedy: no action is held
    plain = HeldExploration(max_steps=1)
    t2 = np.stack([plain(greedy, 0.5, 35) for _ in range(200)])
    assert (t2 >= 0).mean() == pytest.approx(0.5, abs=0.05)


def test_factory_sets_the_hold_from_seconds():
    cfg = compose(OV + ["method=ddqn", "learner.exploration_hold_max_s=2.0"])
    model = make_learner(cfg, SwarmVecEnv(SwarmEnv(cfg)))
    assert model.explore.max_steps == 40  # 2 s / 0.05 s
    cfg = compose(OV + ["method=envelope", "learner.exploration_hold_max_s=0"])
    assert make_learner(cfg, SwarmVecEnv(SwarmEnv(cfg))).explore.max_steps == 1
