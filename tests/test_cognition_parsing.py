"""Parsing of edge and HAPS answers; malformed answers keep the last valid weights."""

import numpy as np
import pytest

from hetnet_uav.cognition.parsing import parse_directives, parse_weights
from hetnet_uav.cognition.wrapper import CognitiveSwarmEnv
from cognition_helpers import FakeSwarmEnv, ScriptedBackend, cfg_for

# answer -> weights it yields (None: a failure, the last valid weights stay)
CASES = [
    ("[0.2, 0.1, 0.7]", [0.2, 0.1, 0.7]),
    ("[1, 1, 2]", [0.25, 0.25, 0.5]),  # renormalized onto the simplex
    ("Sure! [0.5, 0.3, 0.2] is my choice.", [0.5, 0.3, 0.2]),
    ("[w1, w2, w3] = [0.6, 0.2, 0.2]", [0.6, 0.2, 0.2]),  # echoed format skipped
    ("[-0.2, 0.5, 0.5]", [0.0, 0.5, 0.5]),  # negative clipped to 0
    ("[-1, 3, 1]", [0.0, 0.75, 0.25]),
    ("<think>maybe [9, 9, 9]</think>[0.1, 0.1, 0.8]", [0.1, 0.1, 0.8]),
    ("[2e-1, 1e-1, 7e-1]", [0.2, 0.1, 0.7]),
    ("[0.2, 0.1, 0.7] and later [1, 0, 0]", [0.2, 0.1, 0.7]),  # first list wins
    ("", None),
    ("I think safety matters most.", None),
    ("[0.5, 0.5]", None),  # wrong arity
    ("[0.2, 0.1, 0.3, 0.4]", None),
    ("[nan, 0.5, 0.5]", None),
    ("[inf, 0.1, 0.1]", None),
    ("[0, 0, 0]", None),  # all zero
    ("[-1, -2, -3]", None),  # all zero after clipping
    ("[0.2,, 0.7]", None),
    ("[1.2.3, 0, 1]", None),
    (None, None),
]


@pytest.mark.parametrize("answer, expected", CASES)
def test_parse_weights_table(answer, expected):
    p = parse_weights(answer)
    if expected is None:
        assert not p.ok and p.weights is None
    else:
        assert p.ok
        np.testing.assert_allclose(p.weights, np.asarray(expected) / np.sum(expected), atol=1e-12)
        assert p.weights.sum() == pytest.approx(1.0) and (p.weights >= 0).all()


def test_malformed_answers_keep_last_valid_weights_in_a_run():
    """Through the wrapper: one UAV, one answer per T_LLM tick from the table; after each
    answer lands (t_edge later) the UAV's weights are the parsed ones or the previous ones."""
    answers = [a for a, _ in CASES]
    it = iter(answers)
    backend = ScriptedBackend(lambda req: next(it))
    cfg = cfg_for("cognition.trigger=always", num_uavs=1)
    env = FakeSwarmEnv(num_uavs=1)
    w = CognitiveSwarmEnv(
        env, cfg, None, edge_backend=backend, haps_backend=ScriptedBackend(lambda r: "Z1: Idle")
    )
    w.reset()
    expected_w = np.array([1 / 3, 1 / 3, 1 / 3])
    failures = 0
    for k, (_, exp) in enumerate(CASES):
        for _ in range(20):
            w.step(np.zeros(1, dtype=int))
        # tick k at step 20k, answer applied at step 20k + 12; we are at 20(k+1) now
        if exp is not None:
            expected_w = np.asarray(exp) / np.sum(exp)
        else:
            failures += 1
        np.testing.assert_allclose(
            env.weights[0], expected_w, atol=1e-12, err_msg=f"case {k}: {CASES[k][0]!r}"
        )
    assert w.totals["edge_failures"] == failures
    recs = [r for r in w.transcript.records if r["tier"] == "edge"]
    assert len(recs) == len(CASES)
    assert [r["failure"] for r in recs] == [e is None for _, e in CASES]
    w.close()


@pytest.mark.parametrize(
    "answer, expected",
    [
        ("Z1: Offload\nZ2: Idle", [1, 0]),
        ("  Z1: Recall \n\nZ2: Offload\n", [2, 1]),
        ("<think>hmm</think>Z1: Idle\nZ2: Recall", [0, 2]),
        ('{"Z1": "Offload", "Z2": "Recall"}', [1, 2]),
        ('{"directives": {"Z1": "Idle", "Z2": "Idle"}}', [0, 0]),
        ("Z1: Offload", None),  # a zone missing
        ("Z1: Offload\nZ2: Idle\nZ3: Idle", None),  # extra zone
        ("Z2: Idle\nZ1: Offload", None),  # out of order
        ("Z1: offload\nZ2: Idle", None),  # case-sensitive
        ("Z1: Offload, Z2: Idle", None),
        ("Z1: Offload\nZ2: Idle because it is calm", None),
        ("**Z1**: Offload\nZ2: Idle", None),
        ('{"Z1": "Offload"}', None),
        ('{"Z1": "Offload", "Z2": "Sleep"}', None),
        ("{not json", None),
        ("", None),
        (None, None),
    ],
)
def test_parse_directives_strict(answer, expected):
    p = parse_directives(answer, 2)
    if expected is None:
        assert not p.ok
    else:
        assert p.ok and p.directives.tolist() == expected


def test_haps_failure_falls_back_to_idle_and_is_counted():
    answers = iter(["Z1: Offload\nZ2: Recall", "garbage", "Z1: Recall\nZ2: Idle"])
    cfg = cfg_for(num_uavs=2)
    env = FakeSwarmEnv(num_uavs=2)
    w = CognitiveSwarmEnv(
        env,
        cfg,
        None,
        edge_backend=ScriptedBackend(lambda r: "[1, 0, 0]"),
        haps_backend=ScriptedBackend(lambda r: next(answers)),
    )
    w.reset()
    for _ in range(299):  # HAPS ticks at steps 0, 100, 200 -> applied at 51, 151, 251
        w.step(np.zeros(2, dtype=int))
    assert env.directives_log == [(51, [1, 2]), (151, [0, 0]), (251, [2, 0])]
    assert w.totals["haps_failures"] == 1 and w.totals["haps_calls"] == 3
    w.close()
