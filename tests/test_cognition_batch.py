"""Batched edge calls (synchronous backends, modeled latency) give exactly what one call at a
time gives: the α sequence, every transcript record (byte for byte but for the session id
and the wall latency), the counters and the replay; the caches behind it stay bounded."""

import json

import numpy as np
import pytest

from hetnet_uav.cognition import edge_agent
from hetnet_uav.cognition.backends.base import Completion, LLMBackend, PrefixedTexts, Request, RequestBatch
from hetnet_uav.cognition.backends.rule import RuleEdgeBackend
from hetnet_uav.cognition.edge_agent import EdgeAgents
from hetnet_uav.cognition.prompts import EDGE_ROLE, is_plain
from hetnet_uav.cognition.scheduler import CallScheduler, TicketBatch
from hetnet_uav.cognition.records import BatchEncoder, prompt_hash
from hetnet_uav.cognition.transcript import TranscriptWriter, read_transcript, segments
from hetnet_uav.cognition.wrapper import CognitiveSwarmEnv
from cognition_helpers import FakeSwarmEnv, ScriptedBackend, cfg_for

NONDETERMINISTIC = ("session", "wall_latency_s")  # uuid per wrapper; measured wall time


def _real_run(tmp_path, batch: bool, steps: int = 125, overrides=(), keep_lines=False, m: int = 40):
    """A seeded run on the real SwarmEnv (M UAVs, 1.3 s flights: calls outstanding when a flight ends)."""
    from hetnet_uav.config import compose
    from hetnet_uav.env.core import SwarmEnv

    cfg = compose(["method=hier_llm", f"scenario.num_uavs={m}", "scenario.t_max_s=1.3", "seed=5", *overrides])
    env = SwarmEnv(cfg)
    run_dir = tmp_path / ("batch" if batch else "single")
    w = CognitiveSwarmEnv(env, cfg, run_dir, batch_calls=batch)
    if keep_lines:  # file and in-memory records: the lines can be checked against json.dumps
        w.transcript.close()
        w.transcript = TranscriptWriter(run_dir / "llm_transcript.jsonl", keep_in_memory=True, fast=True,
                                        segment_bytes=0, background=True)
    w.reset(seed=5)
    rng = np.random.default_rng(5)
    alphas, calls = [], []
    for _ in range(steps):
        prim = rng.integers(0, env.num_primitives, size=env.num_uavs)
        info = w.step(env.join_action(prim, env.serving))[4]
        alphas.append(np.array(env.weights))
        calls.append(info["llm_edge_calls"])
    totals = dict(w.totals)
    w.close()
    records = list(w.transcript.records) if keep_lines else None
    return dict(alphas=np.array(alphas), calls=calls, totals=totals, dir=run_dir, records=records, w=w)


def _strip(rec: dict) -> dict:
    return {k: v for k, v in rec.items() if k not in NONDETERMINISTIC}


@pytest.mark.parametrize("trigger,plain", [("threshold", True), ("always", True), ("threshold", False)])
def test_batched_run_equals_one_call_at_a_time(tmp_path, monkeypatch, trigger, plain):
    """``plain=False``: prompt bodies not vouched plain (the records escape the whole prompt)."""
    if not plain:
        monkeypatch.setattr(edge_agent, "_PLAIN_PARTS", False)
    with_bodies = []
    submit = CallScheduler.submit_batch
    monkeypatch.setattr(CallScheduler, "submit_batch",
                        lambda self, reqs, step: with_bodies.append(reqs.bodies is not None) or submit(self, reqs, step))
    over = (f"cognition.trigger={trigger}",)
    single, batch = _real_run(tmp_path, False, overrides=over), _real_run(tmp_path, True, overrides=over)
    assert not single["w"].edge_sched.batches and batch["w"].edge_sched.batchable
    np.testing.assert_array_equal(batch["alphas"], single["alphas"])
    assert batch["calls"] == single["calls"] and batch["totals"] == single["totals"]
    recs_s = [_strip(r) for r in read_transcript(single["dir"] / "llm_transcript.jsonl")]
    recs_b = [_strip(r) for r in read_transcript(batch["dir"] / "llm_transcript.jsonl")]
    assert recs_b == recs_s  # same records, same order
    outcomes = {r["outcome"] for r in recs_b}
    assert {"ok", "discarded", "unresolved"} <= outcomes, outcomes  # flights ended with a call outstanding
    assert len({r["request_step"] for r in recs_b if r["tier"] == "edge"}) >= 6
    assert with_bodies and set(with_bodies) == {plain}


def test_batched_lines_are_json_dumps_of_the_records(tmp_path):
    """The file-only run's lines (the batch encoder) are ``json.dumps`` of the records of the same
    run kept in memory (the reference), but for the session id and the wall latency."""
    run = _real_run(tmp_path / "file", True)
    ref = _real_run(tmp_path / "kept", True, keep_lines=True)
    lines = (run["dir"] / "llm_transcript.jsonl").read_text(encoding="utf-8").splitlines()
    assert len(lines) == len(ref["records"]) > 50
    session = json.loads(lines[0])["session"]
    for line, rec in zip(lines, ref["records"]):
        rec = dict(rec, session=session, wall_latency_s=json.loads(line)["wall_latency_s"])
        assert line == json.dumps(rec, ensure_ascii=False)


def test_replay_of_a_batched_run_is_exact_batched_or_not(tmp_path):
    rec = _real_run(tmp_path, True)
    path = rec["dir"] / "llm_transcript.jsonl"
    over = ("llm=replay", f"llm.edge.transcript={path}", f"llm.haps.transcript={path}")
    for batch in (True, False):
        rep = _real_run(tmp_path / f"rep{batch}", batch, overrides=over)
        np.testing.assert_array_equal(rep["alphas"], rec["alphas"])
        assert rep["totals"] == rec["totals"]


def _fake_run(edge, batch: bool, steps=45, m=4, end_at=None):
    cfg = cfg_for("cognition.trigger=always", num_uavs=m)
    env = FakeSwarmEnv(num_uavs=m)
    env.end_at = dict(end_at or {})
    w = CognitiveSwarmEnv(env, cfg, None, edge_backend=edge, haps_backend=ScriptedBackend(lambda r: "Z1: Idle\nZ2: Idle"),
                          batch_calls=batch)
    w.reset()
    log = []
    for _ in range(steps):
        w.step(np.zeros(m, dtype=int))
        log.append(env.weights.copy())
    return w, np.array(log)


def _answer_by_caller(r):
    """UAV 1 answers nonsense, UAV 2 an error (None), UAV 3 a clipped list; UAV 0 well."""
    return {0: "[0.2, 0.1, 0.7]", 1: "no idea", 2: None, 3: "[-1, 2, 2]"}[r.caller]


def test_a_malformed_answer_in_a_batch_fails_alone():
    runs = [_fake_run(ScriptedBackend(_answer_by_caller), b, end_at={30: [0]}) for b in (False, True)]
    (w1, log1), (w2, log2) = runs
    np.testing.assert_array_equal(log2, log1)
    np.testing.assert_allclose(log2[12 - 1, 0], [0.2, 0.1, 0.7])
    np.testing.assert_allclose(log2[12 - 1, 1:3], np.full((2, 3), 1 / 3))  # failures keep their weights
    np.testing.assert_allclose(log2[12 - 1, 3], [0.0, 0.5, 0.5])
    assert w2.totals == w1.totals and w2.totals["edge_failures"] == 2 * 2  # ticks 0 and 20 resolved by step 45
    assert w2.flight_failures.tolist() == w1.flight_failures.tolist()
    assert [_strip(r) for r in w2.transcript.records] == [_strip(r) for r in w1.transcript.records]
    outcomes = [(r["caller"], r["outcome"]) for r in w2.transcript.records if r["request_step"] == 0]
    assert outcomes == [(0, "ok"), (1, "no_list"), (2, "error"), (3, "clipped")]


class _BatchRaises(ScriptedBackend):
    """``complete_batch`` raises; ``complete`` raises for UAV 2 only."""

    def complete_batch(self, requests):
        raise RuntimeError("batch endpoint down")

    def complete(self, request):
        if request.caller == 2:
            raise ValueError("bad request")
        return super().complete(request)


def test_a_raising_batch_is_asked_call_by_call():
    w, log = _fake_run(_BatchRaises(lambda r: "[0.5, 0.25, 0.25]"), True, steps=13)
    recs = {r["caller"]: r for r in w.transcript.records if r["tier"] == "edge"}
    assert recs[2]["outcome"] == "error" and recs[2]["error"] == "ValueError: bad request"
    assert all(recs[u]["outcome"] == "ok" for u in (0, 1, 3))
    np.testing.assert_allclose(log[-1, [0, 1, 3]], np.tile([0.5, 0.25, 0.25], (3, 1)))
    np.testing.assert_allclose(log[-1, 2], np.full(3, 1 / 3))


@pytest.mark.parametrize("callers", [[0, 3, 4, 8, 11], [8, 3, 11, 0, 4]])  # ascending (binary search), not
def test_discard_marks_exactly_the_open_calls_of_ended_flights(callers):
    sched = CallScheduler(ScriptedBackend(lambda r: "[1, 0, 0]"), 0.6, 0.05)
    b = sched.submit_batch(RequestBatch("edge", callers, list("abcde"), 1.0), step=20)
    assert b.callers_sorted is (callers == sorted(callers))
    b.open[callers.index(4)] = False  # decided already: never marked
    sched.discard([4, 11, 12, -1, 0, 5])  # absent callers, one past the largest, below the smallest
    assert [c for c, s in zip(callers, b.stale) if s] == [c for c in callers if c in (11, 0)]
    (r,) = sched.resolve_batches(21)
    assert sorted(b.callers[r.pos].tolist()) == [0, 11] and r.discarded.all() and not sched._batch_flagged


def test_scheduler_batch_bookkeeping():
    sched = CallScheduler(ScriptedBackend(lambda r: "[1, 0, 0]"), 0.6, 0.05)
    assert sched.batchable
    b = sched.submit_batch(RequestBatch("edge", [4, 7, 9], ["a", "b", "c"], 1.0), step=20)
    assert isinstance(b, TicketBatch) and b.due.tolist() == [32, 32, 32]
    assert sched.busy_mask(10).nonzero()[0].tolist() == [4, 7, 9] and sched.busy(7) and not sched.busy(5)
    assert not sched.has_work(25)
    sched.discard([7])
    assert sched.has_work(25)
    (r,) = sched.resolve_batches(25)
    assert r.pos.tolist() == [1] and r.discarded.tolist() == [True]
    assert sched.busy_mask(10).nonzero()[0].tolist() == [4, 9] and not sched.has_work(31)
    (r,) = sched.resolve_batches(32)
    assert r.pos.tolist() == [0, 2] and not r.discarded.any() and not sched.batches
    t = b.ticket(2)  # per-call view keeps every field of the completion but the wall latency
    assert t.request == Request("edge", 9, "c", 1.0) and t.due_step == 32
    assert t.completion == Completion("[1, 0, 0]", None, b.wall_latency_s)
    with pytest.raises(RuntimeError, match="synchronous"):
        CallScheduler(ScriptedBackend(lambda r: ""), 0.6, 0.05, mode="measured").submit_batch(
            RequestBatch("edge", [0], ["a"], 0.0), 0)


def test_rule_answer_cache_is_exact_and_bounded():
    prompts = []
    for zone, link, target in [("Warning", "Stable", "Far"), ("Safe", "Degraded", "Near"),
                               ("Critical", "Hand-over", "Approaching"), ("Safe", "Stable", "Near")]:
        for k in range(6):
            ex = (f"[Historical Examples]: When Neighbor was {zone} and Link was {link}, optimal weights were "
                  f"(0.{k}, 0.1, 0.7) to x.")
            state = (f"[Current State]: Distance to target is {target}. Neighbor UAV-{k} is in the {zone} zone "
                     f"({k}.5m). Network link to TBS-1 is {link}.")
            prompts.append("\n".join([EDGE_ROLE, state, ex, "[Task]: ..."]))
    small, fresh = RuleEdgeBackend(cache_size=5), RuleEdgeBackend()
    for p in prompts * 2:
        assert small.answer(p) == fresh.answer(p) == RuleEdgeBackend().answer(p)
        assert small._answer_to.cache_info().currsize <= 5
    batch = small.complete_batch(RequestBatch("edge", list(range(len(prompts))), prompts, 0.0))
    assert [c.text for c in batch] == [fresh.answer(p) for p in prompts]
    assert fresh._answer_to.cache_info().currsize == len(prompts)  # 24 distinct (descriptors, examples)


_S = "[Current State]: Distance to target is Near. Neighbor UAV-7 is in the Critical zone (3.1m). Network link to TBS-2 is Degraded."
_E = ("[Historical Example]: When Neighbor was Critical and Link was Degraded, optimal weights were "
      "(0.1, 0.25, 0.65) to x.")


_CRITICAL = "[0.1, 0.05, 0.85]"  # the table's Critical row
_BLENDED = "[0.1, 0.15, 0.75]"  # (0.1, 0.05, 0.85) / 2 + (0.1, 0.25, 0.65) / 2
_UNREAD = "I cannot read the current state."
_NO_NEIGHBOUR = _S.replace("Neighbor UAV-7 is in the Critical zone (3.1m)", "No neighbor UAV is within range")


@pytest.mark.parametrize("prompt,plain,blended", [
    ("\n".join([EDGE_ROLE, _S, _E, "[Task]: t"]), _CRITICAL, _BLENDED),  # the built layout
    ("\n".join([EDGE_ROLE, _S, _E]), _CRITICAL, _BLENDED),  # examples last
    ("\n".join([EDGE_ROLE, _S + " more", _E]), _CRITICAL, _BLENDED),  # text after the state
    ("\n".join([EDGE_ROLE, "[Current State]: junk. " + _S[17:], _E]), _CRITICAL, _BLENDED),  # later on
    # a state line cut short: the rest is on the next line (the state must be on one line)
    ("\n".join([EDGE_ROLE, _S[:_S.index("(") + 5], "x). Network link to HAPS is Stable.", _E]),
     _UNREAD, _UNREAD),
    ("\n".join([EDGE_ROLE, _NO_NEIGHBOUR, _E]), "[0.6, 0.25, 0.15]", "[0.6, 0.25, 0.15]"),  # Safe, Degraded
    ("\n".join([EDGE_ROLE, _S, "[Task]: t", _E]), _CRITICAL, _BLENDED),  # examples not next
    ("\n".join([EDGE_ROLE, _E, _S]), _CRITICAL, _BLENDED),  # examples first
    ("\n".join([EDGE_ROLE, _S]), _CRITICAL, _CRITICAL),  # no examples
    ("\n".join([EDGE_ROLE, _S.replace("TBS-2", "TBS 2"), _E]), _UNREAD, _UNREAD),  # a name with a space
    ("\n".join([EDGE_ROLE, _S[16:], _E]), _UNREAD, _UNREAD),  # no [Current State] head
])
@pytest.mark.parametrize("blend", [0.0, 0.5])
def test_rule_answers_from_the_state_and_examples_lines(prompt, plain, blended, blend):
    """The answer, worked out by hand, wherever the two lines are; a batch of bodies after one
    role line (a tick's) gives the answers of the whole prompts."""
    backend = RuleEdgeBackend(example_blend=blend)
    assert backend.answer(prompt) == (blended if blend else plain)
    body = prompt[len(EDGE_ROLE) + 1:]
    texts = PrefixedTexts(EDGE_ROLE + "\n", [body, "junk", ""])
    assert list(texts) == [prompt, EDGE_ROLE + "\njunk", EDGE_ROLE + "\n"] and texts[1:] == list(texts)[1:]
    batch = RuleEdgeBackend(example_blend=blend).complete_batch(RequestBatch("edge", [0, 1, 2], texts, 0.0))
    assert [c.text for c in batch] == [backend.answer(t) for t in texts]
    # every body of the layout (the column path) and the same body again (its cached answer)
    texts = PrefixedTexts(EDGE_ROLE + "\n", [body, body])
    fresh = RuleEdgeBackend(example_blend=blend)
    for _ in range(2):
        batch = fresh.complete_batch(RequestBatch("edge", [0, 1], texts, 0.0))
        assert [c.text for c in batch] == [backend.answer(prompt)] * 2


def test_parse_cache_is_bounded_and_read_only(monkeypatch):
    monkeypatch.setattr(edge_agent, "CACHE_SIZE", 3)
    agents = EdgeAgents(cfg_for(num_uavs=2), 2)
    for k in range(10):
        p = agents.parse(f"[0.{k}, 0.5, 0.5]")
        assert p.ok and not p.weights.flags.writeable and len(agents._parsed) <= 3
    assert agents.parse("[0.9, 0.5, 0.5]") is agents.parse("[0.9, 0.5, 0.5]")
    assert agents.parse(None).status == "no_answer" and not agents.parse("nope").ok


def test_fast_prompts_equal_the_reference(monkeypatch):
    """Random memory (including weights of 0 and 1 and rounding halves) and states."""
    monkeypatch.setattr(edge_agent, "CACHE_SIZE", 7)  # clears the caches on the way
    m = 40
    cfg = cfg_for(num_uavs=m)
    agents = EdgeAgents(cfg, m)
    rng = np.random.default_rng(2)
    mem = agents.memory
    for t in range(6):  # few experiences, half failures: some UAVs have fewer than K to show
        kin = rng.normal(size=(m, 6)) * 30
        mem.open(np.arange(m), kin, rng.integers(0, 3, m), rng.integers(0, 3, m), rng.integers(0, 3, m))
        w = rng.dirichlet(np.ones(3), m)
        w[:5] = [[1.0, 0.0, 0.0], [0.125, 0.375, 0.5], [0.005, 0.015, 0.98], [1 / 3, 1 / 3, 1 / 3], [0.0, 0.5, 0.5]]
        mem.close(np.arange(m), rng.normal(-10, 10, m), rng.random(m) < 0.2, w, -10.0)
    env = FakeSwarmEnv(num_uavs=m)
    env.pos_m = rng.uniform(0, 60, size=(m, 3))
    env.pos_m[:3] += 1e4 * np.arange(1, 4)[:, None]  # alone: no neighbour in range
    env.wr_mbps = rng.uniform(-5, 40, m)
    env.serving = rng.integers(0, env.num_nodes, m)
    snap = env.snapshot()
    sem = agents.semantic_state(snap)
    idx = np.arange(m)
    slots, found = mem.retrieve(idx, agents.kinematic_state(snap), agents.k)
    assert found.any() and not found.all() and not found.any(axis=1).all()
    fast, bodies = agents._prompts_fast(idx, sem, slots, found, snap["node_names"])
    assert fast == agents._prompts_reference(idx, sem, slots, found, snap["node_names"])
    assert any("Neighbor UAV-" in p for p in fast) and any("No neighbor" in p for p in fast)
    # the bodies the transcript writes without escaping: the prompts after the role line, plain
    assert [EDGE_ROLE + "\n" + s for s in bodies] == fast and all(is_plain(s) for s in bodies)
    enc = BatchEncoder(EDGE_ROLE + "\n", m)
    assert _joined(enc.prompt_groups(None, bodies)) == _joined(enc.prompt_groups(fast))
    # a node name that JSON must escape: no bodies (the prompts are escaped as usual)
    names = list(snap["node_names"])
    names[int(env.serving[0])] = 'TBS "north"'
    fast2, bodies2 = agents._prompts_fast(idx, sem, slots, found, names)
    assert bodies2 is None and 'TBS "north"' in fast2[0]
    assert fast2 == agents._prompts_reference(idx, sem, slots, found, names)


@pytest.mark.parametrize("prompt", [
    EDGE_ROLE + "\n[Current State]: plain ascii.\n[Task]: x",
    EDGE_ROLE + '\nquote " backslash \\ tab \t ctrl \x01 unicode é ∑ \U0001f600',
    "no prefix \n α",
    EDGE_ROLE,  # the prefix without its newline
    "",
])
def test_prompt_groups_equal_json_and_sha256(prompt):
    (group,) = _joined(BatchEncoder(EDGE_ROLE + "\n", 1).prompt_groups([prompt]))
    assert group == _prompt_group(prompt)


def _joined(groups) -> list[bytes]:
    """Each prompt's group from the pieces of :meth:`BatchEncoder.prompt_groups`."""
    opening, texts, middle, digests = groups
    return [opening + t + middle + d + b'"' for t, d in zip(texts, digests)]


def _prompt_group(prompt: str) -> bytes:
    """The prompt's two fields as ``json.dumps`` writes them in a record, by hand."""
    sha = prompt_hash(prompt)
    return f'"prompt": {json.dumps(prompt, ensure_ascii=False)}, "prompt_sha256": "{sha}"'.encode("utf-8")


@pytest.mark.parametrize("text,plain", [
    ("[Current State]: a.\n[Task]: b", True),
    ("".join(chr(c) for c in range(0x20, 0x7F) if chr(c) not in '"\\') + "\n\n", True),
    ("", True),
    ('say "x"', False), ("back\\slash", False), ("tab\tx", False), ("cr\rx", False), ("\x01", False),
    ("\x7f", False), ("é", False), ("α", False), ("x\n\u2028", False),
])
def test_plain_bodies_encode_as_json_without_escaping(text, plain):
    """:func:`is_plain` admits only text whose JSON is itself with ``\\n`` for newlines."""
    assert is_plain(text) is plain
    if plain:
        (group,) = _joined(BatchEncoder(EDGE_ROLE + "\n", 1).prompt_groups(None, [text]))
        assert group == _prompt_group(EDGE_ROLE + "\n" + text)


def test_background_compression_keeps_every_record(tmp_path):
    path = tmp_path / "llm_transcript.jsonl"
    w = TranscriptWriter(path, segment_bytes=2000, background=True)
    for i in range(300):
        w.write({"i": i, "pad": "x" * 50})
    w.close()  # waits for the last compression
    segs = segments(path)
    assert len(segs) > 3 and all(p.name.endswith(".gz") for p in segs)
    assert [r["i"] for r in read_transcript(path)] == list(range(300))


class _Counting(LLMBackend):
    name = "counting"

    def __init__(self):
        self.calls = 0

    def complete(self, request):
        self.calls += 1
        return Completion(f"[{request.caller + 1}, 1, 1]")


def test_default_complete_batch_loops_over_complete():
    b = _Counting()
    out = b.complete_batch(RequestBatch("edge", [0, 1, 2], ["a", "b", "c"], 0.0))
    assert [c.text for c in out] == ["[1, 1, 1]", "[2, 1, 1]", "[3, 1, 1]"] and b.calls == 3
