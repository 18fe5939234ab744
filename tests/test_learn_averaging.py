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
