"""Replay: a recorded run re-runs exactly from its transcript; missing prompts are clear."""

import json

import numpy as np
import pytest

from hetnet_uav.cognition.backends.base import Request
from hetnet_uav.cognition.backends.replay import ReplayBackend, ReplayMissError
from hetnet_uav.cognition.testing_server import FakeChatServer, Reply
from hetnet_uav.cognition.transcript import prompt_hash
from hetnet_uav.cognition.wrapper import CognitiveSwarmEnv
from cognition_helpers import FakeSwarmEnv, cfg_for


def _varied_responder(req, i):
    """Answers that depend on the prompt and the request order (like a sampling LLM),
    including failures."""
    p = req["messages"][-1]["content"]
    if "[Role]: You are the HAPS" in p:
        return Reply(["Z1: Offload\nZ2: Recall", "nonsense"][i % 2])
    h = int(prompt_hash(p)[:6], 16) + i
    if h % 7 == 0:
        return Reply("no idea")
    if h % 11 == 0:
        return Reply(status=500)
    a, b = (h % 10) + 1, (h // 10 % 10) + 1
    return Reply(f"[{a}, {b}, 3]")


def _moving_env():
    env = FakeSwarmEnv(num_uavs=4)
    env.vel_mps[:] = [[5.0, 0, 0], [0, 5.0, 0], [-3.0, 0, 0], [0, 0, 1.0]]
    env.reward_vec[:] = [[1.0, -30.0, 0.0]] * 4  # WR-heavy α gives low rewards -> varied triggers
    env.end_at = {70: [2]}
    return env


def _trajectory(w, env, steps):
    w.reset()
    out = []
    for s in range(steps):
        env.pos_m += env.vel_mps * env.dt_s  # simple kinematics so prompts change
        env.wr_mbps = 30.0 * np.cos(0.02 * (s + np.arange(4) * 7))
        env.pos_m[1] = env.pos_m[0] + [8.0 * np.cos(0.01 * s), 4.0, 0]  # UAV 1 near UAV 0
        w.step(np.zeros(4, dtype=int))
        out.append(env.weights.copy())
    return np.array(out), list(env.directives_log)


def test_replay_reproduces_recorded_alpha_trajectory_exactly(tmp_path):
    rec_dir, rep_dir = tmp_path / "rec", tmp_path / "rep"
    with FakeChatServer(_varied_responder, latency_s=0.005) as server:
        cfg = cfg_for(
            "llm=openai",
            f"llm.edge.base_url={server.base_url}",
            f"llm.haps.base_url={server.base_url}",
            "llm.edge.max_retries=0",
            num_uavs=4,
        )
        env = _moving_env()
        w = CognitiveSwarmEnv(env, cfg, rec_dir)
        recorded, rec_dirs = _trajectory(w, env, 230)
        w.close()
    transcript = rec_dir / "llm_transcript.jsonl"
    n_rec = sum(1 for _ in open(transcript))
    assert n_rec == w.totals["edge_calls"] + w.totals["haps_calls"] and w.totals["edge_failures"] > 0
    assert len(np.unique(recorded.reshape(-1, 3), axis=0)) > 5  # a non-trivial trajectory

    cfg_r = cfg_for("llm=replay", f"llm.edge.transcript={transcript}", num_uavs=4)
    env_r = _moving_env()
    w_r = CognitiveSwarmEnv(env_r, cfg_r, rep_dir)
    replayed, rep_dirs = _trajectory(w_r, env_r, 230)
    w_r.close()
    np.testing.assert_array_equal(replayed, recorded)
    assert rep_dirs == rec_dirs
    assert w_r.totals["edge_failures"] == w.totals["edge_failures"]


def _write(path, records):
    with open(path, "w") as fh:
        for r in records:
            fh.write(json.dumps(r) + "\n")


def test_missing_prompt_error_or_fallback(tmp_path):
    path = tmp_path / "t.jsonl"
    _write(
        path,
        [
            {
                "tier": "edge",
                "caller": 0,
                "sim_time_s": 1.0,
                "prompt": "known",
                "prompt_sha256": prompt_hash("known"),
                "answer": "[1, 0, 0]",
                "request_step": 20,
                "resolved_step": 32,
                "applied_step": 32,
            }
        ],
    )
    b = ReplayBackend(path, "edge", on_missing="error")
    c = b.complete(Request("edge", 0, "known", 1.0))
    assert c.text == "[1, 0, 0]" and c.recorded_delay_steps == 12
    with pytest.raises(ReplayMissError, match=r"not in .*t\.jsonl.*on_missing=fallback"):
        b.complete(Request("edge", 3, "never seen", 2.0))
    fb = ReplayBackend(path, "edge", on_missing="fallback")
    c = fb.complete(Request("edge", 3, "never seen", 2.0))
    assert c.text is None and c.error == "replay_missing"


def test_replay_miss_in_a_run_raises_clearly_or_counts(tmp_path):
    path = tmp_path / "empty.jsonl"
    _write(path, [])
    env = FakeSwarmEnv(num_uavs=2)
    cfg = cfg_for("llm=replay", f"llm.edge.transcript={path}", "cognition.trigger=always", num_uavs=2)
    w = CognitiveSwarmEnv(env, cfg, None)
    with pytest.raises(ReplayMissError):
        w.reset()  # the tick at t = 0 asks
    w.close()
    cfg = cfg_for(
        "llm=replay",
        f"llm.edge.transcript={path}",
        "llm.edge.on_missing=fallback",
        "llm.haps.on_missing=fallback",
        "cognition.trigger=always",
        num_uavs=2,
    )
    w = CognitiveSwarmEnv(FakeSwarmEnv(num_uavs=2), cfg, None)
    w.reset()
    for _ in range(40):
        w.step(np.zeros(2, dtype=int))
    assert w.totals["edge_failures"] == 4 and w.totals["haps_failures"] == 0  # HAPS answer due at 51
    w.close()


def test_replay_without_transcript_is_a_config_error():
    from hetnet_uav.cognition import wrap_env
    from hetnet_uav.config import ConfigError

    # No transcript at all: the config itself is rejected, before any env is built.
    with pytest.raises(ConfigError, match="llm.edge.transcript") as err:
        cfg_for("llm=replay", num_uavs=2)
    assert "\n" not in str(err.value)
    # A transcript path that does not exist: rejected when the backend is built.
    cfg = cfg_for("llm=replay", "llm.edge.transcript=/nonexistent/llm_transcript.jsonl", num_uavs=2)
    with pytest.raises(ConfigError, match="llm.edge.transcript") as err:
        wrap_env(FakeSwarmEnv(num_uavs=2), cfg, None)
    assert "\n" not in str(err.value)
    with pytest.raises(FileNotFoundError, match="llm.edge.transcript"):
        ReplayBackend("/nonexistent/llm_transcript.jsonl", "edge")


def test_replay_on_the_real_env(tmp_path):
    """Record a hier_llm run on SwarmEnv against the local server, replay it offline: the
    α trajectory and the HAPS directives are identical."""
    from hetnet_uav.config import compose
    from hetnet_uav.env.core import SwarmEnv

    def run(overrides, run_dir):
        cfg = compose(["method=hier_llm", "scenario.num_uavs=4", "cognition.trigger=always", *overrides])
        env = SwarmEnv(cfg)
        w = CognitiveSwarmEnv(env, cfg, run_dir)
        w.reset(seed=11)
        rng = np.random.default_rng(5)
        alphas, dirs = [], []
        for _ in range(130):
            info = w.step(env.join_action(rng.integers(0, env.num_primitives, 4), env.serving))[4]
            alphas.append(np.array(env.weights))
            dirs.append(info["haps_directives"])
        w.close()
        return np.array(alphas), np.array(dirs), w.totals

    with FakeChatServer(_varied_responder) as server:
        rec_a, rec_d, rec_t = run(["llm=openai", f"llm.edge.base_url={server.base_url}",
                                   f"llm.haps.base_url={server.base_url}", "llm.edge.max_retries=0"], tmp_path / "rec")
    rep_a, rep_d, rep_t = run(["llm=replay", f"llm.edge.transcript={tmp_path / 'rec' / 'llm_transcript.jsonl'}"],
                              tmp_path / "rep")
    assert rec_t["edge_calls"] == 28 and rec_t["edge_failures"] == rep_t["edge_failures"]
    np.testing.assert_array_equal(rep_a, rec_a)
    np.testing.assert_array_equal(rep_d, rec_d)
