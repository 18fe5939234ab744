"""Semantic discretization, the golden prompt of the paper's box, the rule stand-in."""

import numpy as np
import pytest

from hetnet_uav.cognition.backends.rule import RuleEdgeBackend, RuleHapsBackend
from hetnet_uav.cognition.edge_agent import EdgeAgents
from hetnet_uav.cognition.prompts import (
    build_edge_prompt,
    build_haps_prompt,
    edge_current_state,
    edge_example,
)
from hetnet_uav.cognition.semantics import (
    APPROACHING,
    CRITICAL,
    DEGRADED,
    FAR,
    HANDOVER,
    NEAR,
    SAFE,
    STABLE,
    WARNING,
    SemanticThresholds,
    link_state,
    nearest_neighbours,
    neighbour_zone,
    target_state,
)
from cognition_helpers import FakeSwarmEnv, cfg_for

TH = SemanticThresholds(
    d_safe_m=5.0, warning_factor=3.0, wr_stable_mbps=20.0, target_near_m=50.0, target_far_m=200.0
)

PAPER_BOX = (
    "[Role]: You are an autonomous UAV edge-agent navigating a 3D corridor. Your task is to dynamically tune "
    "the multi-objective DRL reward weights (α1, α2, α3) for Transit Efficiency, Network Reliability, and "
    "Safety.\n"
    "[Current State]: Distance to target is Approaching. Neighbor UAV-3 is in the Warning zone (7.2m). "
    "Network link to TBS-2 is Stable.\n"
    "[Historical Example]: When Neighbor was Warning and Link was Stable, optimal weights were "
    "(0.2, 0.1, 0.7) "
    "to heavily prioritize collision avoidance over forward transit.\n"
    "[Task]: Based on the current state, output the updated scalarization weights in the exact format "
    "[w1, w2, w3]. Do not output conversational text or explanations."
)


def test_zone_link_target_boundaries():
    # Critical d < d_safe = 5; Warning 5 <= d <= 15; Safe d > 15 (Sec. IV-D)
    d = np.array([0.0, 4.999, 5.0, 10.0, 15.0, 15.001, 60.0, np.inf])
    assert neighbour_zone(d, TH).tolist() == [CRITICAL, CRITICAL, WARNING, WARNING, WARNING, SAFE, SAFE, SAFE]
    # Stable WR >= 20; Degraded 0 <= WR < 20; Hand-over WR < 0
    wr = np.array([120.0, 20.0, 19.999, 0.0, -0.001, -5.0])
    assert link_state(wr, TH).tolist() == [STABLE, STABLE, DEGRADED, DEGRADED, HANDOVER, HANDOVER]
    t = np.array([10.0, 50.0, 50.01, 200.0, 200.01])
    assert target_state(t, TH).tolist() == [NEAR, NEAR, APPROACHING, APPROACHING, FAR]


def test_nearest_neighbour_respects_sensing_range():
    pos = np.array([[0.0, 0, 0], [3.0, 4.0, 0.0], [100.0, 0, 0]])
    ids, dist = nearest_neighbours(pos, sensing_range_m=50.0)
    assert ids.tolist() == [1, 0, -1]
    assert dist[:2].tolist() == [5.0, 5.0] and np.isinf(dist[2])


def test_golden_prompt_reproduces_the_paper_box():
    # crafted state: target 120 m away (Approaching), UAV-3 at 7.2 m (Warning), on TBS-2 with 35 Mbps
    state = edge_current_state(
        APPROACHING,
        3,
        int(neighbour_zone(np.array([7.2]), TH)[0]),
        7.2,
        "TBS-2",
        int(link_state(np.array([35.0]), TH)[0]),
    )
    prompt = build_edge_prompt(state, [edge_example(WARNING, STABLE, (0.2, 0.1, 0.7))])
    assert prompt == PAPER_BOX


def test_golden_prompt_from_an_env_snapshot_and_memory():
    """The same text, end to end: env state -> L(o) -> memory retrieval -> prompt."""
    cfg = cfg_for(num_uavs=4)
    env = FakeSwarmEnv(num_uavs=4)
    env.pos_m = np.array([[500.0, 500, 100], [800.0, 800, 100], [200.0, 200, 100], [507.2, 500, 100]])
    env.target_m = env.pos_m + np.array([120.0, 0, 0])  # Approaching (50 < 120 <= 200)
    env.serving[:] = 1  # TBS-2
    env.wr_mbps[:] = 35.0  # Stable
    agents = EdgeAgents(cfg, 4)
    snap = env.snapshot()
    # one past successful experience of UAV 0 in the same situation with weights (0.2, 0.1, 0.7)
    kin = agents.kinematic_state(snap)
    agents.memory.open(
        np.array([0]), kin[:1], np.array([WARNING]), np.array([STABLE]), np.array([APPROACHING])
    )
    agents.memory.close(np.array([0]), np.array([5.0]), np.array([False]), np.array([[0.2, 0.1, 0.7]]), -10.0)
    tick = agents.tick(snap, np.zeros(4), np.zeros(4, dtype=bool), np.zeros(4, dtype=bool))
    assert 0 in tick.idx.tolist()  # Warning neighbour triggers reflection
    assert tick.prompts[tick.idx.tolist().index(0)] == PAPER_BOX


def test_rule_edge_mapping_reads_the_prompt():
    rule = RuleEdgeBackend(example_blend=0.5)

    def ask(target, nid, zone, link, examples=()):
        p = build_edge_prompt(
            edge_current_state(target, nid, zone, 9.0, "TBS-1", link), [edge_example(*e) for e in examples]
        )
        return rule.answer(p)

    assert ask(APPROACHING, 3, CRITICAL, STABLE) == "[0.1, 0.05, 0.85]"
    assert ask(FAR, 3, WARNING, HANDOVER) == "[0.2, 0.1, 0.7]"  # the paper's example
    assert ask(FAR, -1, SAFE, HANDOVER) == "[0.6, 0.25, 0.15]"
    assert ask(NEAR, -1, SAFE, DEGRADED) == "[0.6, 0.25, 0.15]"
    assert ask(NEAR, -1, SAFE, STABLE) == ask(FAR, -1, SAFE, STABLE) == "[0.77, 0.08, 0.15]"  # Table I's α
    # matching examples (Warning, Stable) average to (0.4, 0.1, 0.5); 0.5 blend with (0.2, 0.1, 0.7)
    ex = [
        (WARNING, STABLE, (0.3, 0.1, 0.6)),
        (WARNING, STABLE, (0.5, 0.1, 0.4)),
        (SAFE, STABLE, (1.0, 0.0, 0.0)),
    ]
    expected = 0.5 * np.array([0.2, 0.1, 0.7]) + 0.5 * np.array([0.4, 0.1, 0.5])
    got = np.array([float(x) for x in ask(FAR, 3, WARNING, STABLE, ex).strip("[]").split(",")])
    np.testing.assert_allclose(got, expected, atol=0.005)
    assert rule.answer("free text without a state") == "I cannot read the current state."


def test_haps_prompt_and_rule_thresholds():
    prompt = build_haps_prompt(
        ["TBS-1", "TBS-2", "TBS-3", "HAPS"],
        [5, 4, 1, 2],
        [5, 5, 5, 5],
        42e6,
        100e6,
        [5, 4, 1, 0],
        [0, 1, 2, -1],
    )
    assert "TBS-1 5/5, TBS-2 4/5, TBS-3 1/5, HAPS 2/5" in prompt
    assert "HAPS backhaul in use: 42.0 of 100.0 Mbps" in prompt
    assert "Z1 (home TBS-1) 5, Z2 (home TBS-2) 4, Z3 (home TBS-3) 1, Z4 (no TBS) 0" in prompt
    assert "Z1 to Z4" in prompt
    rule = RuleHapsBackend(near_quota_fraction=0.8, rule="near_quota")
    # near quota: n >= 0.8 * 5 = 4 -> TBS-1, TBS-2 offload; HAPS not congested (2 < 5, 42 < 80 Mbps)
    assert rule.answer(prompt) == "Z1: Offload\nZ2: Offload\nZ3: Idle\nZ4: Idle"
    # HAPS congested by backhaul (85 >= 80 Mbps): zones whose TBS has room and holds UAVs recall
    p2 = build_haps_prompt(["TBS-1", "TBS-2", "HAPS"], [1, 4, 3], [5, 5, 5], 85e6, 100e6, [2, 3], [0, 1])
    assert rule.answer(p2) == "Z1: Recall\nZ2: Offload"
    # every node near quota: nowhere to offload -> Idle
    p3 = build_haps_prompt(["TBS-1", "HAPS"], [5, 4], [5, 5], 10e6, 100e6, [6], [0])
    assert rule.answer(p3) == "Z1: Idle"


def test_haps_breach_rule_acts_only_on_exceeded_quotas():
    rule = RuleHapsBackend(rule="breach")
    # 4/5 and 5/5 breach nothing: Idle everywhere (near_quota would offload Z1 and Z2)
    p = build_haps_prompt(["TBS-1", "TBS-2", "TBS-3", "HAPS"], [5, 4, 1, 2], [5] * 4, 42e6, 100e6,
                          [5, 4, 1, 0], [0, 1, 2, -1])
    assert rule.answer(p) == "Z1: Idle\nZ2: Idle\nZ3: Idle\nZ4: Idle"
    # TBS-1 at 7/5 with room elsewhere: Offload; HAPS at 6/5: zones whose TBS has room recall, a full one not
    p2 = build_haps_prompt(["TBS-1", "TBS-2", "TBS-3", "HAPS"], [7, 3, 5, 6], [5] * 4, 100e6, 100e6,
                           [7, 3, 5], [0, 1, 2])
    assert rule.answer(p2) == "Z1: Offload\nZ2: Recall\nZ3: Idle"
    # an overloaded TBS with nowhere to go (every other node full): Idle; empty zones: Idle
    p3 = build_haps_prompt(["TBS-1", "TBS-2", "HAPS"], [6, 5, 5], [5] * 3, 100e6, 100e6, [6, 0], [0, 1])
    assert rule.answer(p3) == "Z1: Idle\nZ2: Idle"
    with pytest.raises(ValueError, match="haps_rule"):
        RuleHapsBackend(rule="always")


def test_haps_offload_rule_is_breach_without_recall():
    assert RuleHapsBackend().rule == "near_quota"  # the default: the paper's rule
    rule = RuleHapsBackend(rule="offload")
    # TBS-1 at 7/5 with room elsewhere: Offload; the HAPS at 6/5 recalls nobody (breach: Z2 Recall)
    p = build_haps_prompt(["TBS-1", "TBS-2", "TBS-3", "HAPS"], [7, 3, 5, 6], [5] * 4, 100e6, 100e6,
                          [7, 3, 5], [0, 1, 2])
    assert rule.answer(p) == "Z1: Offload\nZ2: Idle\nZ3: Idle"
    # nowhere to offload to: Idle
    p2 = build_haps_prompt(["TBS-1", "TBS-2", "HAPS"], [6, 5, 5], [5] * 3, 100e6, 100e6, [6, 0], [0, 1])
    assert rule.answer(p2) == "Z1: Idle\nZ2: Idle"


@pytest.mark.parametrize(
    "w, text",
    [
        ((0.2, 0.1, 0.7), "(0.2, 0.1, 0.7) to heavily prioritize collision avoidance over forward transit"),
        ((0.45, 0.35, 0.2), "(0.45, 0.35, 0.2) to prioritize forward transit over network reliability"),
    ],
)
def test_example_rationale(w, text):
    assert text in edge_example(SAFE, STABLE, w)
