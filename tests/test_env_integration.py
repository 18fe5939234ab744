"""SwarmEnv on the real swarm (sim, dyn physics) and the real ITNTN (radio)."""

from __future__ import annotations

import functools
import math
import warnings

import numpy as np
import pytest

from hetnet_uav.config import compose
from hetnet_uav.env import OFFLOAD, RECALL, SwarmEnv
from hetnet_uav.env.parallel import HMOPOMDPParallelEnv
from hetnet_uav.env.vec import SwarmVecEnv

SPEED_OF_LIGHT_MPS = 299_792_458.0


@functools.lru_cache(maxsize=None)
def cfg_of(*overrides):
    """Composed (read-only) config; cached because composing takes ~0.5 s."""
    return compose(list(overrides))


def env_of(*overrides):
    return SwarmEnv(cfg_of(*overrides))


def stay(env, primitive=0):
    """Actions: the given primitive, requesting the current serving node (no handover)."""
    return env.join_action(np.full(env.num_uavs, primitive), env.serving)


# ----------------------------------------------------------------------------- PettingZoo
@pytest.mark.parametrize("m", [1, 5, 30])
def test_parallel_api_test(m):
    from pettingzoo.test import parallel_api_test

    par = HMOPOMDPParallelEnv(cfg_of(f"scenario.num_uavs={m}", "scenario.t_max_s=0.5"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any API warning (missing keys, dead agents) fails
        parallel_api_test(par, num_cycles=25)
    # flights of 10 steps ended: replacement agents joined under new names
    assert any("." in a for a in par.possible_agents)
    assert len(par.agents) == m or len(par.agents) == 0


def test_parallel_seed_test():
    from pettingzoo.test import parallel_seed_test

    cfg = cfg_of("scenario.num_uavs=3", "scenario.t_max_s=0.5")
    parallel_seed_test(lambda: HMOPOMDPParallelEnv(cfg, max_cycles=30), num_cycles=25)


def test_parallel_vector_rewards_and_agent_replacement():
    par = HMOPOMDPParallelEnv(cfg_of("scenario.num_uavs=3", "scenario.t_max_s=0.1"))
    obs, infos = par.reset(seed=3)
    assert par.agents == ["uav_0", "uav_1", "uav_2"]
    assert par.reward_space("uav_0").shape == (3,)
    acts = {a: 0 for a in par.agents}
    _, rew, term, trunc, _ = par.step(acts)
    assert all(r.shape == (3,) and r.dtype == np.float32 for r in rew.values())
    _, rew, term, trunc, infos = par.step({a: 0 for a in par.agents})  # T_max = 2 steps
    assert all(trunc[a] for a in ("uav_0", "uav_1", "uav_2"))
    assert par.agents == ["uav_0.1", "uav_1.1", "uav_2.1"]
    assert infos["uav_1"]["episode"]["survival_steps"] == 2
    assert par.slot_of("uav_2.1") == 2


def test_scalarized_parallel_env_uses_per_agent_alpha():
    from hetnet_uav.env.wrappers import ScalarizedParallelEnv

    par = ScalarizedParallelEnv(HMOPOMDPParallelEnv(cfg_of("scenario.num_uavs=2")))
    par.reset(seed=0)
    par.set_weights("uav_1", [0.0, 1.0, 0.0])
    _, rew, _, _, infos = par.step({"uav_0": 0, "uav_1": 0})
    assert rew["uav_1"] == pytest.approx(float(infos["uav_1"]["reward_vector"][1]))
    alpha0 = np.array([1.0, 0.1, 0.2]) / 1.3
    assert rew["uav_0"] == pytest.approx(float(alpha0 @ infos["uav_0"]["reward_vector"]), rel=1e-6)


# ----------------------------------------------------------------------------- SB3 VecEnv
def test_vecenv_shapes_terminal_observation_and_single_slot_reset():
    env = env_of("scenario.num_uavs=4")
    vec = SwarmVecEnv(env)
    obs = vec.reset()
    assert vec.num_envs == 4 and obs.shape == (4, env.obs_dim) and obs.dtype == np.float32
    # slot 2 is dropped just above the ground with a downward speed: only it ends next step
    inner = env.swarm
    p = np.array(inner.pos_m[2])
    p[2] = 0.02
    inner.set_state([2], p[None], vel_mps=np.array([[0.0, 0.0, -3.0]]))
    steps_before = env.metrics.steps.copy()
    vec.step_async(stay(env))
    obs, rew, dones, infos = vec.step_wait()
    assert obs.shape == (4, env.obs_dim) and obs.dtype == np.float32
    assert rew.shape == (4,) and rew.dtype == np.float32 and dones.dtype == bool
    assert dones.tolist() == [False, False, True, False]
    assert "terminal_observation" in infos[2] and all("terminal_observation" not in infos[i] for i in (0, 1, 3))
    assert infos[2]["terminal_observation"].shape == (env.obs_dim,)
    assert infos[2]["TimeLimit.truncated"] is False
    assert infos[2]["uav_episode"]["crash_cause"] == "ground"
    # the slot restarted (new flight at its spawn), the others continue their flights
    assert env.metrics.steps.tolist() == [steps_before[0] + 1, steps_before[1] + 1, 0, steps_before[3] + 1]
    np.testing.assert_allclose(inner.pos_m[2], inner.spawn_m[2])
    assert not np.allclose(obs[2], infos[2]["terminal_observation"])
    for i in range(4):  # scalar reward = alpha . r_vec (alpha in force during the step)
        assert rew[i] == pytest.approx(float(np.dot(env.reward_model.default_alpha, infos[i]["reward_vector"])),
                                       rel=1e-5, abs=1e-6)
    assert infos[2]["reward_vector"][2] == -100.0  # rho_crash on the ground crash


def test_final_obs_rows_of_ended_flights_equal_a_full_build_before_the_respawn():
    """Only the ended rows are built from the pre-respawn state; they must equal the rows of
    a whole observation of that state (neighbours, loads and zones included)."""
    env = env_of("scenario.num_uavs=300")  # the congested corridor: a crash and respawn every few steps
    env.reset(seed=3)
    captured = {}
    respawn = env.swarm.respawn

    def spy(idx):
        captured["obs"] = env._observe()  # every row, in the state the flights ended in
        return respawn(idx)

    env.swarm.respawn = spy
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(150):
        captured.clear()
        obs, _, _, _, info = env.step(rng.integers(0, env.n_actions, env.num_uavs))
        ended = info["ended"]
        if not ended.any():
            assert "obs" not in captured and info["final_obs"] is obs
            continue
        np.testing.assert_array_equal(info["final_obs"][ended], captured["obs"][ended])
        np.testing.assert_array_equal(info["final_obs"][~ended], obs[~ended])
        assert not np.array_equal(info["final_obs"][ended], obs[ended])  # respawned: a new first observation
        checked += int(ended.sum())
    assert checked >= 3, checked


def test_vecenv_env_method_is_slot_aware():
    env = env_of("scenario.num_uavs=3")
    vec = SwarmVecEnv(env)
    vec.reset()
    vec.env_method("set_weights", [0.0, 0.0, 1.0], indices=[1])
    assert env.weights[1].tolist() == [0.0, 0.0, 1.0]
    np.testing.assert_allclose(env.weights[[0, 2]], np.tile(np.array([1.0, 0.1, 0.2]) / 1.3, (2, 1)))
    assert vec.get_attr("num_nodes", indices=[0, 2]) == [env.num_nodes] * 2
    with pytest.raises(ValueError, match="indices=None"):
        vec.env_method("reset", indices=[0])
    with pytest.raises(ValueError, match="per-slot"):
        vec.set_attr("foo", 1, indices=[0])


def test_vecmonitor_episode_stats_and_truncation_flag():
    from stable_baselines3.common.vec_env import VecMonitor

    env = env_of("scenario.num_uavs=3", "scenario.t_max_s=0.3")  # 6 steps
    vec = VecMonitor(SwarmVecEnv(env))
    vec.reset()
    ret = np.zeros(3)
    for t in range(6):
        vec.step_async(stay(env))
        _, rew, dones, infos = vec.step_wait()
        ret += rew
    for i in range(3):
        if infos[i]["uav_episode"]["crash_cause"] != "none":
            continue  # a crash ended it earlier (not expected while hovering)
        assert dones[i] and infos[i]["TimeLimit.truncated"] is True
        assert infos[i]["episode"]["l"] == 6
        assert infos[i]["episode"]["r"] == pytest.approx(ret[i], rel=1e-4)
        assert infos[i]["uav_episode"]["scalar_return"] == pytest.approx(ret[i], rel=1e-4)


def test_sb3_dqn_runs_unchanged_on_the_adapter():
    from stable_baselines3 import DQN
    from stable_baselines3.common.vec_env import VecMonitor

    vec = VecMonitor(SwarmVecEnv(env_of("scenario.num_uavs=4", "scenario.t_max_s=1.0")))
    model = DQN("MlpPolicy", vec, learning_starts=40, buffer_size=1000, batch_size=16, train_freq=1,
                policy_kwargs={"net_arch": [16]}, seed=0, device="cpu")
    model.learn(total_timesteps=200)
    assert model.num_timesteps >= 200
    assert model.replay_buffer.size() > 0


# ----------------------------------------------------------------------------- rewards
def test_reward_components_hand_computed_on_crafted_state():
    # no TBS: both UAVs on the HAPS; no fading, always LoS; backhaul cap out of the way
    env = env_of("scenario.num_uavs=2", "scenario.num_tbs=0", "radio.channel.fading=false",
                 "radio.channel.los_model=always_los", "radio.haps.capacity_bps=1e12")
    env.reset(seed=0)
    sw = env.swarm
    pos = np.array([[400.0, 500.0, 100.0], [600.0, 500.0, 150.0]])
    tgt = pos + np.array([[30.0, 40.0, 0.0], [0.0, 0.0, 20.0]])
    sw.set_state([0, 1], pos, target_m=tgt)
    _, r, te, _, info = env.step(stay(env))
    assert not te.any()
    x = np.asarray(sw.pos_m)
    # R_tran = exp(-||x - x_target|| / d_scale) - lambda ||a_mot||^2 + (d_prev - d) / 0.6 m,
    # d_scale = 100 m, lambda = 0.1; d_prev = 50 m and 20 m (no arrival: both outside 10 m)
    d = np.linalg.norm(x - tgt, axis=1)
    a_mot = np.asarray(sw.a_mot)
    progress = (np.array([50.0, 20.0]) - d) / 0.6
    np.testing.assert_allclose(r[:, 0], np.exp(-d / 100.0) - 0.1 * (a_mot ** 2).sum(1) + progress, rtol=1e-5)
    # WR: Friis at 2 GHz, P = 40 dBm, G = 30 dBi, N_0 B = -174 dBm/Hz + 10 log10(20 MHz); B_c shared by 2
    haps = np.asarray(env.network.node_pos_m)[-1]
    dist = np.linalg.norm(x - haps, axis=1)
    rx_dbm = 40.0 + 30.0 - 20.0 * np.log10(4 * math.pi * dist * 2.0e9 / SPEED_OF_LIGHT_MPS)
    sinr_db = rx_dbm - (-174.0 + 10.0 * math.log10(20e6))
    rate_mbps = 20e6 / 2 * np.log2(1.0 + 10.0 ** (sinr_db / 10.0)) / 1e6
    np.testing.assert_allclose(r[:, 1], rate_mbps / 20.0, rtol=1e-6)  # WR / 20 Mbps
    assert (r[:, 2] == 0.0).all()  # 200 m apart: no crash, outside the Warning zone


def test_haps_backhaul_cap_enters_wr():
    env = env_of("scenario.num_uavs=2", "scenario.num_tbs=0", "radio.channel.fading=false",
                 "radio.channel.los_model=always_los")
    env.reset(seed=0)
    _, r, _, _, _ = env.step(stay(env))
    # both demand more than C_max / 2: the cap scales them to a total of C_max = 100 Mbps
    assert r[:, 1].sum() == pytest.approx(100.0 / 20.0, rel=1e-6) and (r[:, 1] < 100.0 / 20.0).all()  # WR / 20
    assert env.haps_reward() == pytest.approx(100.0)  # eta_1 * 100 Mbps, no overload


def test_separation_terminates_exactly_the_two_and_m_stays_constant():
    env = env_of("scenario.num_uavs=5")
    env.reset(seed=1)
    sw = env.swarm
    p = np.array(sw.pos_m[1])
    sw.set_state([3], (p + np.array([3.0, 0.0, 0.0]))[None])  # 3 m < d_safe = 5 m
    obs, r, te, tr, info = env.step(stay(env))
    assert te.tolist() == [False, True, False, True, False]
    # rho_crash and -10 (1 - 3 m / 15 m) of Warning-zone depth (both hover: still ~3 m apart)
    assert r[1, 2] == pytest.approx(-108.0, abs=0.05) and r[3, 2] == pytest.approx(-108.0, abs=0.05)
    assert (r[[0, 2, 4], 2] == 0.0).all()
    assert info["separation_pairs"].tolist() == [[1, 3]]
    assert sorted((e["uav"], e["collision"], e["crash_cause"]) for e in info["episodes"]) == \
        [(1, 1, "separation"), (3, 1, "separation")]
    x = np.asarray(sw.pos_m)
    assert x.shape == (5, 3) and obs.shape == (5, env.obs_dim)
    dmat = np.linalg.norm(x[:, None] - x[None], axis=2) + np.eye(5) * 1e9
    assert dmat.min() >= 5.0  # the respawned UAVs keep d_safe
    assert env.metrics.steps.tolist() == [1, 0, 1, 0, 1]


def test_truncation_at_t_max():
    env = env_of("scenario.num_uavs=3", "scenario.t_max_s=0.5")  # 10 control steps
    env.reset(seed=2)
    for t in range(9):
        _, _, te, tr, _ = env.step(stay(env))
        assert not tr.any() and not te.any()
    _, _, te, tr, info = env.step(stay(env))
    assert tr.all() and not te.any()
    assert [e["survival_steps"] for e in info["episodes"]] == [10, 10, 10]
    assert all(e["truncated"] == 1 for e in info["episodes"])


def test_same_seed_same_rollout():
    def rollout(seed):
        env = env_of("scenario.num_uavs=6", "scenario.t_max_s=1.0")
        obs, _ = env.reset(seed=seed)
        acts = np.random.default_rng(0).integers(0, env.n_actions, (40, 6))
        out = [obs]
        rews = []
        for a in acts:
            obs, r, te, tr, info = env.step(a)
            out.append(obs)
            rews.append(r)
        return np.stack(out), np.stack(rews)

    o1, r1 = rollout(7)
    o2, r2 = rollout(7)
    o3, _ = rollout(8)
    assert np.array_equal(o1, o2) and np.array_equal(r1, r2)
    assert not np.array_equal(o1, o3)


# ----------------------------------------------------------------------------- HAPS directives
def _crowd_tbs1(env, n):
    """Place n UAVs around TBS-1 (inside its Voronoi zone), spaced > d_safe."""
    tbs = np.asarray(env.network.node_pos_m)[0]
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pos = np.column_stack([tbs[0] + 60.0 * np.cos(ang), tbs[1] + 60.0 * np.sin(ang), np.full(n, 80.0)])
    env.swarm.set_state(np.arange(n), pos)


def test_haps_reward_and_offload_on_crafted_overload():
    env = env_of("scenario.num_uavs=8", "scenario.num_tbs=4")
    env.reset(seed=0)
    _crowd_tbs1(env, 8)
    a_tbs1 = env.join_action(np.zeros(8), np.zeros(8))
    _, _, _, _, info = env.step(a_tbs1)  # everybody asks for TBS-1 (soft admission grants it)
    assert info["load"][0] == 8 and info["overload"][0] == 3
    # R_T^HAPS = eta_1 sum_m R_m [Mbps] - eta_2 sum_c max(0, n_c - Q_c) = sum R - 50 * 3
    assert env.haps_reward() == pytest.approx(info["rate_bps"].sum() / 1e6 - 50.0 * 3)
    assert (env.zone_of_uav() == 0).all()
    sinr_tbs1 = env.snapshot()["sinr_db"][:, 0]
    env.apply_haps_directive(np.array([OFFLOAD, 0, 0, 0]))
    _, _, _, _, info = env.step(a_tbs1)
    # Offload keeps floor(0.8 * 5) = 4 on TBS-1: the 4 weakest (by SINR to TBS-1) were moved
    moved = np.flatnonzero(info["serving"] != 0)
    assert info["load"][0] == 4
    assert sorted(moved.tolist()) == sorted(np.argsort(sinr_tbs1, kind="stable")[:4].tolist())
    assert info["handover"][moved].all()
    # requests back into TBS-1 are refused while the directive holds
    _, _, _, _, info = env.step(a_tbs1)
    assert info["load"][0] == 4 and info["refused"][moved].all()
    # Idle lifts the override: the requests are granted again
    env.apply_haps_directive(np.zeros(4, dtype=np.int64))
    _, _, _, _, info = env.step(a_tbs1)
    assert info["load"][0] == 8


def test_recall_returns_haps_users_to_the_zone_tbs():
    env = env_of("scenario.num_uavs=8", "scenario.num_tbs=4")
    env.reset(seed=0)
    _crowd_tbs1(env, 8)
    a_haps = env.join_action(np.zeros(8), np.full(8, env.haps_index))
    env.step(a_haps)
    _, _, _, _, info = env.step(a_haps)
    assert (info["serving"] == env.haps_index).all()
    sinr_tbs1 = env.snapshot()["sinr_db"][:, 0]
    env.apply_haps_directive(np.array([RECALL, 0, 0, 0]))
    _, _, _, _, info = env.step(a_haps)
    # room on TBS-1 = floor(1.0 * 5) - 0 = 5: the 5 strongest to TBS-1 return
    back = np.flatnonzero(info["serving"] == 0)
    assert sorted(back.tolist()) == sorted(np.argsort(-sinr_tbs1, kind="stable")[:5].tolist())
    assert (info["serving"][np.setdiff1d(np.arange(8), back)] == env.haps_index).all()
    mo = env.meta_observation()
    assert mo["load"][0] == 5 and mo["uavs_per_zone"][0] == 8 and mo["directive_names"][0] == "Recall"
