"""The A3 time-to-trigger on a learned policy's node choice (learn/handover.py), by hand."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th

from hetnet_uav.learn.handover import TimeToTrigger
from hetnet_uav.learn.toy import ToyVecEnv


def test_a_request_is_executed_at_the_kth_consecutive_step():
    ttt = TimeToTrigger(3)
    serving = np.array([0, 0])
    # UAV 0 asks for node 1 every step; UAV 1 alternates 1, 2, 1 (never 3 in a row)
    out = [ttt(np.array([1, r]), serving).tolist() for r in (1, 2, 1)]
    assert out == [[0, 0], [0, 0], [1, 0]]
    # staying needs no trigger, and resets the count
    assert ttt(np.array([0, 0]), serving).tolist() == [0, 0]
    assert ttt(np.array([1, 1]), serving).tolist() == [0, 0]


def test_a_serving_change_drops_the_pending_request():
    ttt = TimeToTrigger(2)
    assert ttt(np.array([2]), np.array([0])).tolist() == [0]
    # a forced move (or a new flight) puts the UAV on node 1: the count on node 2 restarts
    assert ttt(np.array([2]), np.array([1])).tolist() == [1]
    assert ttt(np.array([2]), np.array([1])).tolist() == [2]
    ttt.reset()
    assert ttt(np.array([2]), np.array([1])).tolist() == [1]


def test_one_step_passes_every_request_and_zero_is_refused():
    assert TimeToTrigger(1)(np.array([3, 1]), np.array([0, 1])).tolist() == [3, 1]
    with pytest.raises(ValueError, match="steps"):
        TimeToTrigger(0)


def test_ddqn_filters_only_deterministic_node_requests():
    """Greedy DDQN actions (primitive * N + node) keep the primitive and hold the node back
    for K steps; the configured 0.2 s at T_fast = 0.05 s is K = 4."""
    from hetnet_uav.config import compose
    from hetnet_uav.learn.ddqn import DoubleDQN
    from hetnet_uav.learn.factory import configure_acting

    model = DoubleDQN("MlpPolicy", ToyVecEnv(1), learning_starts=0, buffer_size=100, seed=0,
                      policy_kwargs=dict(net_arch=[8], action_factors=(2, 2)))
    configure_acting(model, compose(["method=ddqn"]))
    assert model.handover_trigger.steps == 4
    configure_acting(model, compose(["method=ddqn", "learner.tele_time_to_trigger_s=0"]))
    assert model.handover_trigger is None

    def fake_heads(obs):  # node 1 ahead of node 0 by 1.0 [Q units]; primitive 1 best
        b = obs.shape[0]
        return th.zeros(b, 1), th.tensor([[0.0, 1.0]]).expand(b, -1), th.tensor([[0.0, 1.0]]).expand(b, -1)

    model.q_net.heads = fake_heads
    model.policy.q_net_deploy.heads = fake_heads  # the deployed policy acts on the running average
    model.shield = None  # the toy observation has no neighbour block
    model.tele_hysteresis = 0.2
    model.serving_obs_slice = (0, 2)
    model.handover_trigger = TimeToTrigger(3)
    obs = np.array([[1.0, 0.0, 0.0]], np.float32)  # on node 0
    acts = [model.predict(obs, deterministic=True)[0].tolist() for _ in range(3)]
    assert acts == [[2], [2], [3]]  # primitive 1 throughout; node 1 at the third step
    model.exploration_rate = 0.0
    assert model.predict(obs, deterministic=False)[0].tolist() == [3]  # training acts at once
    model.reset_acting_state()
    assert model.predict(obs, deterministic=True)[0].tolist() == [2]
