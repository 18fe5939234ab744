"""SwarmEnv step logic on test doubles whose numbers the test controls (tests/test_env_fakes.py)."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from test_env_fakes import FixedNetwork, KinematicSwarm

from hetnet_uav.config import compose
from hetnet_uav.env import OFFLOAD, RECALL, SwarmEnv

M = 5


@functools.lru_cache(maxsize=None)
def cfg_of(*overrides):
    return compose(list(overrides))


def make_env(m=M, overrides=(), num_tbs=2, **swarm_kw):
    cfg = cfg_of(f"scenario.num_uavs={m}", f"scenario.num_tbs={num_tbs}", *overrides)
    env = SwarmEnv(cfg, swarm=KinematicSwarm(m, **swarm_kw), network=FixedNetwork(m, num_tbs=num_tbs))
    return env


def test_spaces_and_shapes():
    env = make_env()
    obs, info = env.reset(seed=0)
    assert env.n_actions == 7 * 3 and env.action_space.n == 21
    assert obs.shape == (M, env.obs_dim) and obs.dtype == np.float32
    assert env.observation_space.contains(obs[0])
    obs, r, te, tr, info = env.step(np.zeros(M, dtype=np.int64))
    assert r.shape == (M, 3) and r.dtype == np.float32
    assert te.shape == tr.shape == (M,) and te.dtype == bool
    for k in ("handover", "rate_bps", "wr_mbps", "r_tran", "crash", "dist_to_target_m", "serving", "reached"):
        assert np.shape(info[k]) == (M,), k
    assert isinstance(info["throughput_bps"], float) and info["overload"].shape == (3,)


def test_reward_components_hand_computed():
    env = make_env()
    env.reset(seed=0)
    sw, _net = env.swarm, env.network
    # UAV 0 flies +x (a_mot = 0.5 each rotor) toward a target 40 m ahead of its next position,
    # requesting node 2 (the HAPS, 30 Mbps) from node 0: one handover
    start = np.array([100.0, 500.0, 100.0])
    sw.set_state([0], pos_m=start, target_m=start + np.array([40.5, 0.0, 0.0]))
    a = np.zeros(M, dtype=np.int64)
    a[0] = env.join_action(1, 2)
    _, r, te, _, info = env.step(a)
    dist = 40.5 - 10.0 * 0.05  # moved 0.5 m toward it
    # eq. 7 with d_scale 100 m, energy lambda * 4 * 0.5^2, progress (40.5 - 40) m / 0.6 m
    r_tran = math.exp(-dist / 100.0) - 0.1 * 4 * 0.25 + 0.5 / 0.6
    wr = 30.0 - 5.0  # rate of node 2 minus gamma for the handover (the fake radio has no outage)
    assert r[0, 0] == pytest.approx(r_tran, rel=1e-6)
    assert r[0, 1] == pytest.approx(wr / 20.0)  # WR / 20 Mbps
    assert r[0, 2] == 0.0 and not te[0]
    assert info["handover"][0] and info["serving"][0] == 2
    assert info["dist_to_target_m"][0] == pytest.approx(dist)
    # scalar reward with Table I's alpha normalized: (1, 0.1, 0.2) / 1.3
    assert info["scalar_reward"][0] == pytest.approx((r_tran + 0.1 * wr / 20.0) / 1.3, rel=1e-6)
    # UAV 1 hovers on node 0 (10 Mbps), no handover
    assert r[1, 1] == pytest.approx(10.0 / 20.0) and not info["handover"][1]


def test_separation_terminates_exactly_the_two_and_respawns():
    env = make_env()
    env.reset(seed=0)
    sw = env.swarm
    # UAV 1 and 3 are 5.4 m apart, 4.9 m (< d_safe = 5 m) after UAV 1 moves 0.5 m; the rest far apart
    sw.set_state([1, 3], pos_m=np.array([[500.0, 500.0, 100.0], [505.4, 500.0, 100.0]]))
    a = np.zeros(M, dtype=np.int64)
    a[1] = env.join_action(1, 0)  # +x: 0.5 m closer
    for _ in range(3):
        obs, r, te, tr, info = env.step(np.zeros(M, dtype=np.int64))
    obs, r, te, tr, info = env.step(a)
    assert te.tolist() == [False, True, False, True, False] and not tr.any()
    # safety: rho_crash, the Warning-zone penalty -10 (1 - 4.9 m / 15 m) at s', and -30 x the danger
    # of the chosen primitive's closest approach from s (2 s, reach 3 d_safe = 15 m): UAV 1 commands
    # +x (10 m/s) at UAV 3 hovering 5.4 m ahead, t* = 0.54 s, d* = 0, danger (1 - 0)(1 - 0.54 / 2);
    # UAV 3 hovers and closes on nobody: no approach term. The others are far apart.
    warning = -10.0 * (1.0 - 4.9 / 15.0)
    assert r[1, 2] == pytest.approx(-100.0 + warning - 30.0 * (1.0 - 0.54 / 2.0), rel=1e-5)
    assert r[3, 2] == pytest.approx(-100.0 + warning, rel=1e-5)
    assert (r[[0, 2, 4], 2] == 0).all()
    assert sorted(e["uav"] for e in info["episodes"]) == [1, 3]
    for e in info["episodes"]:
        assert e["collision"] == 1 and e["crash_cause"] == "separation" and e["survival_steps"] == 4
        assert e["truncated"] == 0
    assert sw.respawned[-1] == [1, 3]
    # M UAVs still fly: respawned slots have fresh observations, others continue
    assert obs.shape == (M, env.obs_dim)
    assert not np.allclose(obs[1], info["final_obs"][1])
    np.testing.assert_allclose(sw.pos_m[1], sw.spawn_m[1])
    assert env.metrics.steps.tolist() == [4, 0, 4, 0, 4]
    # the next step runs all M and nobody is still in violation
    _, _, te2, _, _ = env.step(np.zeros(M, dtype=np.int64))
    assert not te2.any()


def test_ground_carries_crash_penalty_and_out_of_bounds_too():
    env = make_env()
    env.reset(seed=0)
    env.swarm.set_state([0, 2], pos_m=np.array([[100.0, 500.0, 0.2], [999.9, 500.0, 100.0]]))
    a = np.zeros(M, dtype=np.int64)
    a[0] = env.join_action(6, 0)  # -z into the ground
    a[2] = env.join_action(1, 0)  # +x out of the airspace
    _, r, te, _, info = env.step(a)
    assert te[0] and te[2] and r[0, 2] == -100.0 and r[2, 2] == -100.0
    causes = {e["uav"]: e["crash_cause"] for e in info["episodes"]}
    assert causes == {0: "ground", 2: "out_of_bounds"}
    assert all(e["collision"] == 0 for e in info["episodes"])


def test_truncation_at_t_max():
    env = make_env(overrides=["scenario.t_max_s=0.25"])  # 5 control steps of 0.05 s
    env.reset(seed=0)
    for t in range(4):
        _, _, te, tr, info = env.step(np.zeros(M, dtype=np.int64))
        assert not tr.any() and not te.any()
    _, _, te, tr, info = env.step(np.zeros(M, dtype=np.int64))
    assert tr.all() and not te.any()
    assert len(info["episodes"]) == M
    assert all(e["truncated"] == 1 and e["survival_steps"] == 5 and e["crash_cause"] == "none"
               for e in info["episodes"])
    assert info["episodes"][0]["sim_time_s"] == pytest.approx(0.25)


def test_reaching_the_target_does_not_end_the_flight():
    env = make_env()
    env.reset(seed=0)
    p = np.array([300.0, 300.0, 100.0])
    env.swarm.set_state([0], pos_m=p, target_m=p)
    for _ in range(3):
        _, r, te, tr, info = env.step(np.zeros(M, dtype=np.int64))
        assert info["reached"][0] and not te[0] and not tr[0]
        assert r[0, 0] == pytest.approx(2.0)  # exp(0) with hover's a_mot = 0, no progress, + arrival 1


def test_set_weights_scalarization_and_reset_of_respawned_alpha():
    env = make_env()
    env.reset(seed=0)
    env.set_weights([0.0, 1.0, 0.0], idx=[2])
    with pytest.raises(ValueError, match="simplex"):
        env.set_weights([0.5, 0.5, 0.5])
    _, r, _, _, info = env.step(np.zeros(M, dtype=np.int64))
    assert info["scalar_reward"][2] == pytest.approx(r[2, 1])
    assert info["alpha"][2].tolist() == [0.0, 1.0, 0.0]
    obs = env.step(np.zeros(M, dtype=np.int64))[0]
    col = env.obs_builder.slices["weights"]
    np.testing.assert_allclose(obs[2, col], [0.0, 1.0, 0.0])


def test_offload_directive_changes_association():
    env = make_env(m=8)
    env.network.initial = np.zeros(8, dtype=np.int64)  # all 8 on TBS-1 (Q = 5): overload 3
    env.reset(seed=0)
    # all UAVs sit in TBS-1's area (x < 500)
    env.swarm.set_state(np.arange(8), pos_m=np.column_stack([np.linspace(60, 400, 8), np.full(8, 500.0),
                                                             np.full(8, 100.0)]))
    env.network.sinr_db[:, 0] = np.arange(8.0)  # weakest: UAV 0, 1, 2, 3
    env.network.sinr_db[:, 1] = -3.0
    env.network.sinr_db[:, 2] = 1.0  # HAPS better received than TBS-2
    env.step(np.zeros(8, dtype=np.int64))
    assert env.haps_reward() == pytest.approx(8 * 10.0 - 50.0 * 3)
    z = env.zone_of_uav()
    assert (z == 0).all() and env.num_zones == 2
    env.apply_haps_directive(np.array([OFFLOAD, 0]))
    _, _, _, _, info = env.step(np.zeros(8, dtype=np.int64))
    # keep floor(0.8 * 5) = 4 on TBS-1: the 4 weakest move to the best node with room (HAPS)
    assert info["serving"].tolist() == [2, 2, 2, 2, 0, 0, 0, 0]
    assert info["handover"].tolist() == [True] * 4 + [False] * 4
    # they may not come back while the directive holds: a request for TBS-1 is blocked
    a = env.join_action(np.zeros(8, dtype=np.int64), np.zeros(8, dtype=np.int64))
    _, _, _, _, info = env.step(a)
    assert info["serving"].tolist() == [2, 2, 2, 2, 0, 0, 0, 0]
    mo = env.meta_observation()
    assert mo["load"].tolist() == [4, 0, 4] and mo["directives"].tolist() == [1, 0]
    # Recall with room on TBS-1 (fill to 5): the strongest-to-TBS-1 HAPS user (UAV 3) returns
    env.apply_haps_directive(np.array([RECALL, 0]))
    _, _, _, _, info = env.step(np.full(8, -0, dtype=np.int64) + env.join_action(0, 2))
    assert info["serving"].tolist() == [2, 2, 2, 0, 0, 0, 0, 0]
    # Idle clears the override
    env.apply_haps_directive(np.array([0, 0]))
    env.step(a)
    assert env.network.forced is None and env.network.forbidden is None


def test_action_and_weight_errors_name_the_argument():
    env = make_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions\[0\]"):
        env.step(np.full(M, 21))
    with pytest.raises(ValueError, match="idx"):
        env.set_weights([1.0, 0.0, 0.0], idx=[M])
    with pytest.raises(RuntimeError, match="reset"):
        make_env().step(np.zeros(M, dtype=np.int64))
