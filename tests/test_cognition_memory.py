"""Reflection trigger and few-shot retrieval on crafted states and memories."""

import numpy as np

from hetnet_uav.cognition.edge_agent import EdgeAgents
from hetnet_uav.cognition.memory import FewShotMemory
from hetnet_uav.cognition.semantics import APPROACHING, CRITICAL, DEGRADED, SAFE, STABLE, WARNING
from hetnet_uav.cognition.wrapper import CognitiveSwarmEnv
from cognition_helpers import FakeSwarmEnv, ScriptedBackend, cfg_for


def _sem_env(n=5):
    env = FakeSwarmEnv(num_uavs=n)
    # UAV 0 and 1 4 m apart (Critical), UAV 2 12 m from UAV 1... keep others far
    env.pos_m = np.array(
        [[100.0, 100, 100], [104.0, 100, 100], [300.0, 300, 100], [312.0, 300, 100], [700.0, 700, 100]]
    )[:n]
    env.target_m = env.pos_m + np.array([500.0, 0, 0])
    env.wr_mbps = np.array([30.0, 30.0, 30.0, 30.0, -4.0])[:n]
    return env


def test_threshold_trigger_cases():
    cfg = cfg_for(num_uavs=5)  # rho_thresh = -10, d_safe = 5
    agents = EdgeAgents(cfg, 5)
    sem = agents.semantic_state(_sem_env().snapshot())
    assert sem.neighbour_zone.tolist() == [CRITICAL, CRITICAL, WARNING, WARNING, SAFE]
    have = np.ones(5, dtype=bool)
    calm = np.zeros(5)
    # neighbours (0-3) and the Hand-over link (4) trigger, whatever the reward
    assert agents.triggers(sem, calm, have).tolist() == [True] * 5
    sem.neighbour_zone[:] = SAFE
    sem.link_state[:] = STABLE
    reward = np.array([-10.0, -10.01, -50.0, 3.0, -11.0])
    # reward < rho_thresh = -10 triggers; exactly -10 does not; without a full interval, no trigger
    have = np.array([True, True, True, True, False])
    assert agents.triggers(sem, reward, have).tolist() == [False, True, True, False, False]


def test_return_to_transit_trigger():
    """A Safe UAV reflects again while its weights are off the default α with a Stable link,
    or while it still carries an encounter's safety weight on any link (so the safety weights
    of an encounter do not stick for the rest of the flight)."""
    agents = EdgeAgents(cfg_for(num_uavs=5), 5)
    sem = agents.semantic_state(_sem_env().snapshot())
    sem.neighbour_zone[:] = SAFE
    sem.link_state[:] = [STABLE, STABLE, STABLE, STABLE, DEGRADED]
    default = agents.default_alpha  # (0.769, 0.077, 0.154)
    weights = np.array([default, [0.2, 0.1, 0.7], default + [0.04, -0.02, -0.02], [0.5, 0.3, 0.2], [0.2, 0.1, 0.7]])
    calm, have = np.zeros(5), np.ones(5, dtype=bool)
    assert agents.triggers(sem, calm, have, weights).tolist() == [False, True, False, True, True]
    assert not agents.triggers(sem, calm, have).any()  # without weights: the rule is off
    # on a Degraded link the reliability row (0.6, 0.25, 0.15) stays put: alpha3 0.15 is the default's
    sem.link_state[:] = DEGRADED
    weights = np.array([[0.6, 0.25, 0.15], [0.6, 0.25, 0.21], [0.6, 0.2, 0.2], default, [0.3, 0.1, 0.6]])
    assert agents.triggers(sem, calm, have, weights).tolist() == [False, True, False, False, True]
    # near a neighbour the Warning weights are what the zone asks for: triggered by the zone, as before
    sem.neighbour_zone[:] = WARNING
    assert agents.triggers(sem, calm, have, weights).all()


def test_always_trigger():
    agents = EdgeAgents(cfg_for("cognition.trigger=always", num_uavs=5), 5)
    sem = agents.semantic_state(_sem_env().snapshot())
    sem.neighbour_zone[:] = SAFE
    assert agents.triggers(sem, np.zeros(5), np.zeros(5, dtype=bool)).all()


def test_retrieval_k_nearest_successful():
    mem = FewShotMemory(num_uavs=2, capacity=10, kin_dim=2)
    pts = np.array([[0.0, 0], [1, 0], [2, 0], [3, 0], [0, 4], [10, 10], [0.5, 0], [7, 0]])
    outcome = np.array([0.0, 5.0, -20.0, 1.0, 2.0, 3.0, 0.0, 0.0])  # #2 below rho = -10: failure
    crashed = np.array([False, False, False, False, False, False, True, False])  # #6 crashed: failure
    for i, (p, o, c) in enumerate(zip(pts, outcome, crashed)):
        mem.open(np.array([0]), p[None], np.array([SAFE]), np.array([STABLE]), np.array([APPROACHING]))
        mem.close(np.array([0]), np.array([o]), np.array([c]), np.array([[0.1 * i, 0.0, 1 - 0.1 * i]]), -10.0)
    query = np.array([[0.4, 0.0]])
    slots, found = mem.retrieve(np.array([0]), query, k=3)
    # distances to successful points: #0 0.4, #1 0.6, #3 2.6, #4 4.02, #7 6.6, #5 ~14; #2, #6 excluded
    assert found.all() and slots[0].tolist() == [0, 1, 3]
    np.testing.assert_allclose(mem.weights[0, slots[0], 0], [0.0, 0.1, 0.3])
    slots, found = mem.retrieve(np.array([0]), query, k=10)
    assert found[0].sum() == 6 and slots[0][found[0]].tolist() == [0, 1, 3, 4, 7, 5]
    # UAV 1 has no memory at all
    slots, found = mem.retrieve(np.array([1]), query, k=5)
    assert not found.any()


def test_ring_buffer_overwrites_oldest():
    mem = FewShotMemory(num_uavs=1, capacity=3, kin_dim=1)
    for i in range(5):
        mem.open(np.array([0]), np.array([[float(i)]]), np.array([SAFE]), np.array([STABLE]), np.array([0]))
        mem.close(np.array([0]), np.array([1.0]), np.array([False]), np.array([[1.0, 0, 0]]), -10.0)
    assert sorted(mem.kin[0, :, 0].tolist()) == [2.0, 3.0, 4.0]
    slots, found = mem.retrieve(np.array([0]), np.array([[0.0]]), k=1)
    assert mem.kin[0, slots[0, 0], 0] == 2.0


def test_memory_records_interval_outcome_and_mean_weights_in_a_run():
    """Through the wrapper: the experience opened at tick 0 closes at tick 20 with the
    interval's summed scalar reward and the time-averaged α (answer landed at step 12)."""
    cfg = cfg_for("cognition.trigger=always", num_uavs=1)
    env = FakeSwarmEnv(num_uavs=1)
    env.reward_vec[:] = [1.0, 2.0, -3.0]
    w = CognitiveSwarmEnv(
        env,
        cfg,
        None,
        edge_backend=ScriptedBackend(lambda r: "[1, 0, 0]"),
        haps_backend=ScriptedBackend(lambda r: "Z1: Idle\nZ2: Idle"),
    )
    w.reset()
    for _ in range(20):
        w.step(np.zeros(1, dtype=int))
    mem = w.edge.memory
    slot0 = 0  # first experience of UAV 0
    # steps 1..12 under (1/3,1/3,1/3): scalar 0 each; steps 13..20 under (1,0,0): scalar 1 each
    assert mem.valid[0, slot0] and mem.outcome[0, slot0] == 8.0
    np.testing.assert_allclose(mem.weights[0, slot0], (12 * np.full(3, 1 / 3) + 8 * np.array([1, 0, 0])) / 20)
    assert mem.success[0, slot0]  # 8 >= -10, no crash
    w.close()
