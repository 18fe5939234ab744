"""The batch encoder of the transcript records writes, byte for byte, the reference encoder's lines
(``json_line(record(...))``), and the reference is ``json.dumps`` of the documented fields."""

import json

import numpy as np
import pytest

from hetnet_uav.cognition.backends.base import Completion, Request
from hetnet_uav.cognition.prompts import EDGE_ROLE_LINE
from hetnet_uav.cognition.records import FIELDS, BatchEncoder, json_line, prompt_hash, record


class _Backend:
    name, model = "rule", "rule-edge"


ANSWERS = [  # (completion, outcome, parsed) as the wrapper decides them
    (Completion("[0.2, 0.1, 0.7]"), "ok", (0.2, 0.1, 0.7)),
    (Completion("no idea"), "no_list", None),
    (Completion(None, "ValueError: bad request"), "error", None),
    (Completion("[-1, 2, 2]", attempts=3), "clipped", (0.0, 0.5, 0.5)),
    (Completion('quote " backslash \\ é ∑ \U0001f600 \n'), "no_list", None),
]


def _reference(session, reset, callers, prompts, request_step, step, t_s, wall, answer_of, discarded, dt):
    lines = []
    for u, p, k, d in zip(callers, prompts, answer_of, discarded):
        c, outcome, parsed = ANSWERS[k]
        c = Completion(c.text, c.error, wall, c.attempts)  # a batch's calls share its wall latency
        status = "discarded" if d else "apply"
        rec = record(session, reset, Request("edge", u, p, t_s), request_step, step, status, c,
                     None if d else outcome, None if d else parsed, dt, _Backend())
        lines.append(json_line(rec).encode("utf-8"))
    return b"".join(lines)


@pytest.mark.parametrize("plain", [True, False])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_batch_lines_equal_the_reference_byte_for_byte(plain, seed):
    rng = np.random.default_rng(seed)
    n = 40
    callers = rng.choice(np.arange(-1, 12), size=n).tolist()  # -1 (HAPS naming) and slots past the table
    bodies = [f"[Current State]: UAV {u} at {rng.uniform(0, 1e3):.3f} m.\n[Task]: x {j}"
              for j, u in enumerate(callers)]
    prompts = [EDGE_ROLE_LINE + b for b in bodies] if plain else [f'free "text" é {j}\t' for j in range(n)]
    answer_of = rng.integers(0, len(ANSWERS), size=n).tolist()
    discarded = (rng.random(n) < 0.3).tolist()
    args = ("ab12cd34", 3, callers)
    enc = BatchEncoder(EDGE_ROLE_LINE, 8)
    groups = enc.prompt_groups(None, bodies) if plain else enc.prompt_groups(prompts)
    step, request_step, t_s, wall, dt = 57, 45, 2.25 + 1e-12, 0.0123456789, 0.05
    got = b"".join(enc.lines(*args, groups, request_step, step, t_s, wall, dt, _Backend(), ANSWERS, answer_of,
                             discarded))
    assert got == _reference(*args, prompts, request_step, step, t_s, wall, answer_of, discarded, dt)


def test_the_reference_record_holds_the_documented_fields():
    req = Request("edge", 3, "[Role]: x\n[Task]: y", 1.0000000001)
    c = Completion("[0.2, 0.1, 0.7]", None, 0.1234567891)
    rec = record("s", 2, req, 20, 32, "apply", c, "ok", (0.2, 0.1, 0.7), 0.05, _Backend())
    assert tuple(rec) == FIELDS
    assert rec["caller_name"] == "UAV-3" and rec["sim_time_s"] == 1.0 and rec["applied_step"] == 32
    assert rec["sim_latency_s"] == 0.6 and rec["wall_latency_s"] == 0.123457 and rec["failure"] is False
    assert rec["prompt_sha256"] == prompt_hash(req.prompt) and rec["parsed"] == [0.2, 0.1, 0.7]
    assert json.loads(json_line(rec)) == rec
    gone = record("s", 2, req, 20, 25, "discarded", c, None, None, 0.05, _Backend())
    assert (gone["outcome"], gone["failure"]) == ("discarded", False)
    assert gone["applied_step"] is None and gone["sim_latency_s"] is None
    haps = record("s", 0, Request("haps", -1, "p", 5.0, 2), 100, 151, "timeout", None, None, None, 0.05,
                  _Backend(), haps_reward=float("nan"))
    assert haps["caller_name"] == "HAPS" and haps["outcome"] == "timeout" and haps["failure"] is True
    assert haps["answer"] is None and haps["haps_reward"] is None and list(haps)[-1] == "haps_reward"
