"""Reliability of the LLM tiers (issue 12, items 7-10): parser limits, the circuit breaker
against a hanging server, degraded status and its exit code, degraded jobs in the figures."""

from __future__ import annotations

import json
import threading

import numpy as np
import pytest

from hetnet_uav.cognition.parsing import parse_directives, parse_weights
from hetnet_uav.cognition.scheduler import CircuitBreaker
from hetnet_uav.cognition.testing_server import FakeChatServer, Reply
from hetnet_uav.cognition.wrapper import CognitiveSwarmEnv
from hetnet_uav.experiment.runner import llm_health, llm_summary_line
from cognition_helpers import FakeSwarmEnv, cfg_for


# ----------------------------------------------------------------------------- item 7: the parser
@pytest.mark.parametrize("text, expected", [
    ("[1e308, 1e308, 1e308]", [1 / 3, 1 / 3, 1 / 3]),  # finite but huge: the sum used to overflow to [0, 0, 0]
    ("[1.7976931348623157e308, 0, 1.7976931348623157e308]", [0.5, 0.0, 0.5]),
    ("[1e-320, 1e-320, 2e-320]", [0.25, 0.25, 0.5]),  # subnormal, still valid
    ("[-1e308, 1e308, 1e308]", [0.0, 0.5, 0.5]),  # clipped
    ("[0." + "3" * 5000 + ", 0.3, 0.4]", None),  # long digit string: parsed, checked below
])
def test_huge_and_tiny_finite_weights_land_on_the_simplex(text, expected):
    p = parse_weights(text)
    assert p.ok and np.isfinite(p.weights).all() and (p.weights >= 0).all()
    assert abs(p.weights.sum() - 1.0) < 1e-12
    if expected is not None:
        np.testing.assert_allclose(p.weights, expected, atol=1e-12)


@pytest.mark.parametrize("text, status", [
    ("[1e400, 1, 1]", "not_finite"),  # overflow
    ("[" + "9" * 400 + ", 1, 1]", "not_finite"),  # a 400-digit integer overflows a float
    ("[1e-400, 0, 0]", "all_zero"),  # underflow to 0
    ("[1e-400, 1e-400, 1e-400]", "all_zero"),
    ("[٠.٥, 0.2, 0.3]", "no_list"),  # Arabic-Indic digits are not numbers here
    ("[０.5, 0.2, 0.3]", "no_list"),  # full-width digits
    ("[0.5, 0.2, ３]", "no_list"),
    ("Z١: Idle", "no_list"),
])
def test_overflow_underflow_and_unicode_digits_are_failures(text, status):
    p = parse_weights(text)
    assert not p.ok and p.weights is None and p.status == status


def test_unicode_zone_numbers_fail_the_haps_parse():
    assert parse_directives("Z1: Idle\nZ2: Offload", 2).ok
    assert not parse_directives("Z١: Idle\nZ٢: Offload", 2).ok


def test_a_1e308_answer_through_the_wrapper_is_applied_not_fatal(tmp_path):
    """The answer that used to kill the run with 'alpha ... must lie on the simplex'."""
    from cognition_helpers import ScriptedBackend

    cfg = cfg_for("cognition.trigger=always", num_uavs=2)
    env = FakeSwarmEnv(num_uavs=2)
    w = CognitiveSwarmEnv(env, cfg, None, edge_backend=ScriptedBackend(lambda r: "[1e308, 1e308, 1e308]"),
                          haps_backend=ScriptedBackend(lambda r: "Z1: Idle\nZ2: Idle"))
    w.reset()
    for _ in range(13):
        w.step(np.zeros(2, dtype=int))
    w.close()
    np.testing.assert_allclose(env.weights, np.full((2, 3), 1 / 3))
    assert w.totals["edge_failures"] == 0 and w.totals["edge_applied"] == 2


# ----------------------------------------------------------------------------- item 8: the breaker
class HangingServer(FakeChatServer):
    """Never answers within the client's timeout; released at the end of the test."""

    def __init__(self):
        self.release = threading.Event()
        super().__init__(responder=self._hang)

    def _hang(self, req, i):
        self.release.wait(10.0)
        return Reply("[1, 0, 0]")

    def stop(self):
        self.release.set()
        super().stop()


def _hier_env(server, *extra, num_uavs=2):
    cfg = cfg_for("cognition.trigger=always", "llm=openai", f"llm.edge.base_url={server.base_url}",
                  f"llm.haps.base_url={server.base_url}", "llm.edge.timeout_s=0.2", "llm.haps.timeout_s=0.2",
                  "llm.edge.max_retries=0", "llm.haps.max_retries=0", "llm.edge.retry_backoff_s=0.01",
                  "llm.haps.retry_backoff_s=0.01", "cognition.wait_margin_s=0.5", *extra, num_uavs=num_uavs)
    env = FakeSwarmEnv(num_uavs=num_uavs)
    return CognitiveSwarmEnv(env, cfg, None), env


def test_hanging_server_degrades_the_tier_and_backs_off(caplog):
    """M = 2, edge tick every 20 steps, HAPS every 100: the edge tier fails 2 calls per tick,
    opens after 4 (2 ticks), then sends one probe after 1, 2, 4 ... skipped ticks. The client
    makes exactly that schedule of calls whatever the machine's speed; the server sees at most
    those (on a loaded machine a call can time out before the server has read it)."""
    with HangingServer() as server:
        w, env = _hier_env(server, "cognition.breaker_failures=4", "cognition.breaker_wait_budget_s=1000")
        w.reset()
        steps = 20 * 16  # edge ticks at 0 (reset), 20, ..., 320: 17 ticks
        for _ in range(steps):
            w.step(np.zeros(2, dtype=int))
        edge_requests = [r for r in server.requests if "[Role]: You are the HAPS" not in r["messages"][-1]["content"]]
        stats = w.tier_stats()
        w.close()
    # ticks 0, 20: 2 + 2 calls (4 failures -> open); skip 1 (40); probe 60; skip 2 (80, 100); probe 120;
    # skip 4 (140..200); probe 220; skip 8 (240..380): 4 + 3 probes = 7 requests in 17 ticks
    assert stats["edge"]["calls"] == 7 and stats["edge"]["failures"] == 7
    assert 1 <= len(edge_requests) <= 7, len(edge_requests)
    assert stats["edge"]["degraded"] == 1 and stats["edge"]["state"] != "closed"
    assert stats["edge"]["skipped"] == 17 * 2 - 7
    np.testing.assert_allclose(env.weights, np.full((2, 3), 1 / 3))  # the fallback: last valid weights
    degraded_lines = [r for r in caplog.records if "degraded after" in r.getMessage()]
    assert len([r for r in degraded_lines if "llm.edge" in r.getMessage()]) == 1  # said once


def test_wall_clock_budget_opens_the_breaker_before_the_failure_count():
    with HangingServer() as server:
        w, _ = _hier_env(server, "cognition.breaker_failures=1000", "cognition.breaker_wait_budget_s=0.1",
                         num_uavs=1)
        w.reset()
        for _ in range(20 * 6):  # edge ticks at 0, 20, ..., 120
            w.step(np.zeros(1, dtype=int))
        stats = w.tier_stats()
        w.close()
    # tick 0 fails after >= 0.2 s > 0.1 s budget -> open; skip 20; probe 40 fails; skip 60, 80; probe 100; skip 120
    assert stats["edge"]["calls"] == 3 and stats["edge"]["degraded"] == 1 and stats["edge"]["skipped"] == 4


def test_breaker_recovers_when_the_server_comes_back():
    b = CircuitBreaker("edge", failures=2, retry_ticks=1, max_retry_ticks=4)
    assert b.allowance(3) == 3
    b.record(0, 3)
    assert b.degraded and b.allowance(3) == 0  # skip one tick
    assert b.allowance(3) == 1  # probe
    b.record(1, 0)
    assert not b.degraded and b.allowance(3) == 3 and b.recovered == 1 and b.skipped == 5


def test_rule_backend_never_trips_the_breaker():
    b = CircuitBreaker("edge", failures=1, enabled=False)
    b.record(0, 100)
    assert not b.degraded and b.allowance(5) == 5


# ----------------------------------------------------------------------------- item 9: visibility
def test_failure_fraction_status_and_summary_line():
    llm = {"edge": {"calls": 10, "failures": 10, "skipped": 30, "degraded": 1},
           "haps": {"calls": 4, "failures": 0, "skipped": 0, "degraded": 0}}
    h = llm_health(llm, 0.1)
    assert h["status"] == "completed_degraded" and h["exceeded"]
    assert h["failure_fraction"] == {"edge": 1.0, "haps": 0.0}
    line = llm_summary_line(llm, h)
    assert "edge 10/10 calls failed, 30 skipped (100.0% of decisions fell back), degraded 1x" in line
    assert "haps 0/4" in line
    ok = llm_health({"edge": {"calls": 100, "failures": 0, "skipped": 0}}, 0.1)
    assert ok["status"] == "completed" and not ok["exceeded"]
    few = llm_health({"edge": {"calls": 100, "failures": 5, "skipped": 0}}, 0.1)
    assert few["status"] == "completed_degraded" and not few["exceeded"]  # visible, but exit 0


def test_degraded_jobs_are_listed_beside_failed_ones(tmp_path):
    from omegaconf import OmegaConf

    from hetnet_uav.analysis.loading import load_runs
    from hetnet_uav.config import compose

    cfg = compose(["method=hier_llm", "scenario.num_uavs=3"])
    for name, status in (("good", {"status": "completed"}),
                         ("bad", {"status": "completed_degraded",
                                  "llm": {"edge": {"calls": 8, "failures": 8, "skipped": 20},
                                          "haps": {"calls": 2, "failures": 2, "skipped": 5}},
                                  "failure_fraction": {"edge": 1.0, "haps": 1.0}}),
                         ("broken", {"status": "failed", "error": "boom"})):
        d = tmp_path / name
        (d / ".hydra").mkdir(parents=True)
        OmegaConf.save(cfg, d / ".hydra" / "config.yaml")
        (d / "job_status.json").write_text(json.dumps(status))
        for csv in ("episodes.csv", "eval.csv"):
            (d / csv).write_text("episode,transport_reward,survival_steps,comm_reward,ho_prob\n0,1,2,3,0.1\n")
    rs = load_runs(tmp_path)
    by = {r.name: r for r in rs.runs}
    assert by["bad"].complete and by["bad"].degraded and not by["good"].degraded
    problems = rs.problems()
    assert any(p.startswith("failed: broken") for p in problems)
    assert any(p.startswith("degraded: bad") and "edge 8/8 LLM calls failed, 20 skipped" in p for p in problems)


def test_timeout_inf_is_a_config_error():
    from hetnet_uav.config import ConfigError, compose

    for key in ("llm.edge.timeout_s", "llm.haps.timeout_s"):
        with pytest.raises(ConfigError) as err:
            compose(["llm=openai", f"{key}=inf"])
        assert key in str(err.value) and "finite" in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(ConfigError, match="llm.edge.timeout_s"):
        compose(["llm=openai", "llm.edge.timeout_s=1e300"])


# ------------------------------------------------- issue 34, item 6: a slow-drip server has a deadline
def _edge_records(w):
    return [r for r in w.transcript.records if r["tier"] == "edge"]


def _drip(req, i):
    """Headers at once, then the body a byte every 50 ms: each read is quick, the answer takes ~15 s."""
    return Reply("[0.2, 0.1, 0.7]", drip_s=0.05)


def test_a_slow_drip_answer_fails_at_the_deadline_not_at_the_wait_budget():
    """timeout_s = 0.3 s bounds the whole request: the backend gives up with its deadline error
    (before, each read met its 0.3 s timeout and the scheduler's wait budget cut the call off
    with no answer and no error: outcome ``timeout``)."""
    with FakeChatServer(_drip) as server:
        w, _ = _hier_env(server, "llm.edge.timeout_s=0.3", "cognition.wait_margin_s=3", num_uavs=1)
        w.reset()
        for _ in range(13):  # the tick-0 call is due at step 12
            w.step(np.zeros(1, dtype=int))
        (rec,) = _edge_records(w)
        w.close()
    assert rec["outcome"] == "error" and rec["failure"] and rec["answer"] is None
    assert rec["error"].startswith("Timeout: deadline") and "timeout_s=0.3" in rec["error"]


def test_the_breaker_opens_after_exactly_breaker_failures_calls():
    """M = 2, breaker_failures = 5: ticks 0 and 20 fail 2 calls each; at tick 40 one more call is
    enough to reach 5, so only one goes out (before: both, and the breaker opened after 6)."""
    with FakeChatServer(_drip) as server:
        w, _ = _hier_env(server, "cognition.breaker_failures=5", "cognition.breaker_wait_budget_s=1000",
                         "llm.edge.timeout_s=0.2", num_uavs=2)
        w.reset()
        for _ in range(55):  # ticks 0, 20, 40; the tick-40 calls are due at 52
            w.step(np.zeros(2, dtype=int))
        stats = w.tier_stats()["edge"]
        n_records = len(_edge_records(w))
        w.close()
    assert stats["degraded"] == 1 and stats["calls"] == stats["failures"] == n_records == 5
    assert stats["skipped"] == 1  # the second UAV of tick 40


def test_the_wall_budget_bounds_the_wait_for_a_failing_call():
    """breaker_wait_budget_s = 1.5 s: the tick-0 call fails at its 1 s deadline; the tick-20 call
    is waited on only for what is left of the budget (~0.5 s) and then given up (``timeout``),
    which opens the breaker (before: it was waited on until its own 1 s deadline)."""
    with FakeChatServer(_drip) as server:
        w, _ = _hier_env(server, "cognition.breaker_failures=1000", "cognition.breaker_wait_budget_s=1.5",
                         "llm.edge.timeout_s=1", "cognition.wait_margin_s=3", num_uavs=1)
        w.reset()
        for _ in range(35):
            w.step(np.zeros(1, dtype=int))
        first, second = _edge_records(w)
        stats = w.tier_stats()["edge"]
        w.close()
    assert first["outcome"] == "error" and first["error"].startswith("Timeout: deadline")
    assert second["outcome"] == "timeout" and second["answer"] is None
    assert stats["degraded"] == 1 and stats["calls"] == 2


def test_a_new_wrapper_continues_from_the_breaker_state_it_is_handed():
    """Evaluation after training: the degraded tier stays degraded (its first tick sends nothing)
    instead of failing breaker_failures calls again."""
    with FakeChatServer(lambda req, i: Reply(status=500)) as server:
        w, _ = _hier_env(server, "cognition.breaker_failures=2", num_uavs=2)
        w.reset()
        for _ in range(15):  # tick 0: 2 failures (due at 12) -> open
            w.step(np.zeros(2, dtype=int))
        state = w.breaker_state()
        w.close()
        assert state["edge"]["state"] == "open"
        fresh, _ = _hier_env(server, "cognition.breaker_failures=2", num_uavs=2)
        handed, _ = _hier_env(server, "cognition.breaker_failures=2", num_uavs=2)
        handed.load_breaker_state(state)
        for v in (fresh, handed):
            v.reset()
            for _ in range(15):
                v.step(np.zeros(2, dtype=int))
        got = fresh.tier_stats()["edge"], handed.tier_stats()["edge"]
        fresh.close(), handed.close()
    assert got[0]["calls"] == 2 and got[0]["degraded"] == 1  # a fresh breaker fails two calls again
    assert got[1]["calls"] == 0 and got[1]["skipped"] == 2 and got[1]["degraded"] == 0


def test_evaluation_starts_from_the_training_breaker(tmp_path):
    """run_experiment against a server that always fails: the edge tier opens once in training and
    stays open in evaluation (before, each evaluation wrapper opened it again: degraded 2x)."""
    from hetnet_uav.config import compose
    from hetnet_uav.experiment.runner import run_experiment

    with FakeChatServer(lambda req, i: Reply(status=500)) as server:
        cfg = compose(["method=hier_llm", "train=smoke", "scenario.num_uavs=3", "llm=openai",
                       "llm.haps.backend=rule", f"llm.edge.base_url={server.base_url}",
                       "llm.edge.max_retries=0", "cognition.trigger=always", "train.eval_seeds=[7]",
                       "train.eval_duration_s=10"])
        summary = run_experiment(cfg, tmp_path / "run")
    edge = summary["llm"]["edge"]
    assert edge["degraded"] == 1 and edge["failures"] == edge["calls"] and edge["skipped"] > 0


# ---------------------------------------------- issue 34, item 7: an answer's size is capped
def test_a_huge_answer_is_a_failure_with_a_bounded_excerpt(tmp_path):
    """10 MB of answer (a valid list, then spaces): at most max_answer_bytes are read, the call
    fails, and the transcript keeps an excerpt of ~200 characters, not the answer."""
    from hetnet_uav.cognition.backends.openai_backend import EXCERPT_CHARS
    from hetnet_uav.cognition.transcript import read_transcript

    with FakeChatServer(lambda req, i: Reply("[0.2, 0.1, 0.7]", pad_to=10_000_000)) as server:
        cfg = cfg_for("cognition.trigger=always", "llm=openai", "llm.haps.backend=rule",
                      f"llm.edge.base_url={server.base_url}", "llm.edge.max_retries=0",
                      "llm.edge.max_answer_bytes=4096", num_uavs=1)
        w = CognitiveSwarmEnv(FakeSwarmEnv(num_uavs=1), cfg, tmp_path)
        w.reset()
        for _ in range(13):
            w.step(np.zeros(1, dtype=int))
        w.close()
    (rec,) = [r for r in read_transcript(tmp_path / "llm_transcript.jsonl") if r["tier"] == "edge"]
    assert rec["failure"] and rec["outcome"] == "error" and rec["answer"] is None
    assert rec["error"].startswith("answer_too_long: more than max_answer_bytes=4096")
    assert '"content": "[0.2, 0.1, 0.7]' in rec["error"] and len(rec["error"]) <= 100 + EXCERPT_CHARS + 10
    assert (tmp_path / "llm_transcript.jsonl").stat().st_size < 4096
    assert w.totals["edge_failures"] == 1 and w.totals["edge_applied"] == 0


# ------------------------------------- issue 34, item 8: quiet HTTP client, counters that agree
def test_no_http_request_line_per_call(caplog):
    import logging

    caplog.set_level(logging.INFO)
    with FakeChatServer() as server:
        w, _ = _hier_env(server, num_uavs=1)
        w.reset()
        for _ in range(13):
            w.step(np.zeros(1, dtype=int))
        w.close()
    assert w.totals["edge_calls"] >= 1 and w.totals["edge_applied"] >= 1
    assert not [r for r in caplog.records if "HTTP Request" in r.getMessage()]


def test_the_transcript_and_the_tier_counters_agree(tmp_path):
    """A run's two summaries of the LLM calls (the transcript's records, which `uav-hier train`
    prints first, and the tiers' counters of the status line) agree per tier, with calls
    failed, cut off by the budget, skipped and left outstanding at the end."""
    from hetnet_uav.cli.console import llm_counts
    from hetnet_uav.config import compose
    from hetnet_uav.experiment.runner import run_experiment

    with FakeChatServer(_drip) as server:
        cfg = compose(["method=hier_llm", "train=smoke", "scenario.num_uavs=3", "llm=openai",
                       f"llm.edge.base_url={server.base_url}", f"llm.haps.base_url={server.base_url}",
                       "llm.edge.max_retries=0", "llm.haps.max_retries=0", "llm.edge.timeout_s=0.3",
                       "llm.haps.timeout_s=0.3", "cognition.breaker_wait_budget_s=1",
                       "cognition.wait_margin_s=0.2",
                       "train.eval_seeds=[7,8]", "train.eval_duration_s=6"])
        summary = run_experiment(cfg, tmp_path / "run")
    counts = llm_counts(tmp_path / "run")
    for tier in ("edge", "haps"):
        rec = summary["llm"][tier]
        assert counts[tier] == (rec["calls"], rec["failures"]), (tier, counts, rec)
        assert rec["failures"] > 0


def test_a_resumed_completed_run_reports_the_counts_of_its_transcript(tmp_path):
    """Resuming a completed run (``resume=true``) reports the same LLM counts as the run did and as
    its transcript holds: training's and the evaluation's calls (before: the checkpoint's
    training-only counts, e.g. 6/6 against the transcript's 8/8)."""
    from hetnet_uav.cli.console import llm_counts
    from hetnet_uav.config import compose
    from hetnet_uav.experiment.runner import run_experiment

    over = ["method=hier_llm", "train=smoke", "scenario.num_uavs=3", "train.eval_seeds=[7]",
            "train.eval_duration_s=6", "train.progress=none", "train.tensorboard=false"]
    first = run_experiment(compose(over), tmp_path / "run")
    again = run_experiment(compose(over + ["resume=true"]), tmp_path / "run")
    assert again.get("already_complete")
    counts = llm_counts(tmp_path / "run")
    for tier in ("edge", "haps"):
        assert again["llm"][tier]["calls"] == first["llm"][tier]["calls"] == counts[tier][0] > 0, tier
