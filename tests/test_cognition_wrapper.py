"""``wrap_env`` and the wrapper on the real ``SwarmEnv`` (rule backends)."""

import json

import numpy as np
import pytest

from hetnet_uav.cognition import wrap_env
from hetnet_uav.cognition.wrapper import CognitiveSwarmEnv
from cognition_helpers import FakeSwarmEnv


@pytest.mark.parametrize(
    "method, edge, haps",
    [
        ("ddqn", False, False),
        ("envelope", False, False),
        ("hier_llm", True, True),
        ("edge_only", True, False),
        ("haps_only", False, True),
    ],
)
def test_wrap_env_per_method(method, edge, haps):
    from hetnet_uav.config import compose

    cfg = compose([f"method={method}", "scenario.num_uavs=2"])
    env = FakeSwarmEnv(num_uavs=2)
    env.wr_mbps[:] = -1.0  # Hand-over links: both UAVs reflect at every tick
    w = wrap_env(env, cfg, None)
    if not (edge or haps):
        assert w is env
        return
    assert isinstance(w, CognitiveSwarmEnv) and (w.edge_on, w.haps_on) == (edge, haps)
    w.reset()
    for _ in range(120):
        w.step(np.zeros(2, dtype=int))
    calls = w.stats()
    assert calls["edge_calls"] == (2 * 7 if edge else 0)  # ticks at steps 0, 20, ..., 120
    assert calls["haps_calls"] == (2 if haps else 0)  # HAPS ticks at steps 0 and 100
    assert bool(env.directives_log) == haps  # directive of the tick at 0 lands at 51
    w.close()


@pytest.fixture(scope="module")
def real_run(tmp_path_factory):
    """A short hier_llm run on the real SwarmEnv through the SB3 VecEnv adapter."""
    from hetnet_uav.config import compose
    from hetnet_uav.env.core import SwarmEnv
    from hetnet_uav.env.vec import SwarmVecEnv

    run_dir = tmp_path_factory.mktemp("run")
    cfg = compose(
        [
            "method=hier_llm",
            "scenario.num_uavs=6",
            "scenario.t_max_s=3.0",
            "cognition.trigger=always",
            "seed=3",
        ]
    )
    env = SwarmEnv(cfg)
    w = wrap_env(env, cfg, run_dir)
    vec = SwarmVecEnv(w)
    vec.seed(3)
    obs = vec.reset()
    rng = np.random.default_rng(0)
    episodes, infos_last, alphas = [], [], []
    for _ in range(240):  # 12 s simulated: 4 flights per slot (T_max = 3 s)
        prim = rng.integers(0, env.num_primitives, size=6)
        obs, rew, dones, infos = vec.step(env.join_action(prim, env.serving))
        episodes += vec.episodes
        alphas.append(np.array(env.weights))
        infos_last.append(vec.last_info)
    stats = w.stats()
    vec.close()
    return dict(
        run_dir=run_dir, episodes=episodes, infos=infos_last, alphas=np.array(alphas), stats=stats, env=env
    )


def test_real_env_episode_columns(real_run):
    eps = real_run["episodes"]
    assert len(eps) >= 6
    for ep in eps:
        assert {"llm_calls", "llm_failures", "llm_mean_latency_s", "alpha_1", "alpha_2", "alpha_3"} <= set(ep)
        # a 3 s flight spans 3 reflection ticks with trigger=always; the new flight's first tick
        # may fall at its spawn step, so 2..4 calls
        assert 2 <= ep["llm_calls"] <= 4, ep
        assert ep["llm_failures"] == 0
        assert ep["llm_mean_latency_s"] == pytest.approx(0.6)
        assert ep["alpha_1"] + ep["alpha_2"] + ep["alpha_3"] == pytest.approx(1.0)


def test_real_env_transcript_and_infos(real_run):
    recs = [json.loads(line) for line in open(real_run["run_dir"] / "llm_transcript.jsonl")]
    st = real_run["stats"]
    assert len(recs) == st["edge_calls"] + st["haps_calls"]  # closed: nothing left unwritten
    edge = [r for r in recs if r["tier"] == "edge" and r["outcome"] not in ("discarded", "unresolved")]
    assert edge and all(r["applied_step"] - r["request_step"] == 12 for r in edge)
    assert all(r["prompt"].startswith("[Role]: You are an autonomous UAV edge-agent") for r in edge)
    haps = [r for r in recs if r["tier"] == "haps"]
    assert len(haps) == 3  # t = 0, 5, 10 s
    assert all(r["applied_step"] is None or r["applied_step"] - r["request_step"] == 51 for r in haps)
    macro = [i for i in real_run["infos"] if i["haps_macro_step"]]
    assert len(macro) == 2 and all(np.isfinite(i["haps_macro_reward"]) for i in macro)
    assert real_run["infos"][-1]["haps_directives"].shape == (real_run["env"].num_zones,)
    # α stays on the simplex all along
    a = real_run["alphas"]
    assert np.all(a >= 0) and np.allclose(a.sum(axis=2), 1.0)


def test_observation_shows_new_alpha_from_step_k_plus_12():
    """The α feature of the observation returned at step k + 12 already holds the answer."""
    from hetnet_uav.config import compose
    from hetnet_uav.env.core import SwarmEnv

    from cognition_helpers import ScriptedBackend

    cfg = compose(["method=edge_only", "scenario.num_uavs=3", "cognition.trigger=always"])
    env = SwarmEnv(cfg)
    sl = env.obs_builder.slices["weights"]
    w = CognitiveSwarmEnv(env, cfg, None, edge_backend=ScriptedBackend(lambda r: "[0.2, 0.3, 0.5]"))
    obs, _ = w.reset(seed=0)
    default = np.array(env.weights[0])
    for step in range(1, 13):
        obs, *_ = w.step(env.join_action(np.zeros(3, dtype=int), env.serving))
        expect = [0.2, 0.3, 0.5] if step == 12 else default
        np.testing.assert_allclose(obs[:, sl], np.tile(expect, (3, 1)), atol=1e-6, err_msg=f"step {step}")
    w.close()
