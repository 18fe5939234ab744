"""Env building blocks on crafted arrays: actions, neighbours, observation, rewards, metrics, zones, HAPS."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hetnet_uav.config import compose
from hetnet_uav.env.actions import HybridActionCodec
from hetnet_uav.env.haps import OFFLOAD, RECALL, HapsDirectives, meta_observation
from hetnet_uav.env.metrics import EpisodeAccumulator, crash_cause_codes
from hetnet_uav.env.neighbours import nearest_neighbours
from hetnet_uav.env.observation import ObservationBuilder as _ObservationBuilder
from hetnet_uav.env.observation import ObservationInputs
from hetnet_uav.env.reward import RewardModel, check_simplex, project_to_simplex, scalarize
from hetnet_uav.env.zones import ZoneMap

# hover, +x, -x, +y, -y, +z, -z at 12 / 4 m/s: the default observation's primitive_clearance needs them
PRIMS = [[0, 0, 0], [12, 0, 0], [-12, 0, 0], [0, 12, 0], [0, -12, 0], [0, 0, 4], [0, 0, -4]]


def ObservationBuilder(*args, **kwargs):  # noqa: N802 - the builder with the default primitives
    kwargs.setdefault("primitive_velocity_mps", PRIMS)
    return _ObservationBuilder(*args, **kwargs)


@pytest.fixture(scope="module")
def cfg():
    return compose(["scenario.num_uavs=4", "scenario.num_tbs=2"])


# ----------------------------------------------------------------------------- actions
def test_codec_split_join_roundtrip_and_errors():
    c = HybridActionCodec(7, 5)
    assert c.n_actions == 35
    a = np.arange(35)
    p, n = c.split(a)
    assert np.array_equal(p, a // 5) and np.array_equal(n, a % 5)
    assert np.array_equal(c.join(p, n), a)
    assert c.join(3, 4) == 3 * 5 + 4
    with pytest.raises(ValueError, match=r"actions\[1\]=35"):
        c.check(np.array([0, 35]), 2)
    with pytest.raises(ValueError, match="shape"):
        c.check(np.array([0, 1, 2]), 2)
    with pytest.raises(ValueError, match="node outside"):
        c.join(0, 5)


# ----------------------------------------------------------------------------- neighbours
def test_nearest_neighbours_match_brute_force():
    rng = np.random.default_rng(3)
    pos = rng.uniform(0, 100, (12, 3))
    k, rng_m = 4, 40.0
    idx, dist, mask = nearest_neighbours(pos, k, rng_m)
    for m in range(12):
        d = [(math.dist(pos[m], pos[j]), j) for j in range(12) if j != m]
        d.sort()
        assert idx[m].tolist() == [j for _, j in d[:k]]
        np.testing.assert_allclose(dist[m], [v for v, _ in d[:k]])
        assert mask[m].tolist() == [v <= rng_m for v, _ in d[:k]]


def test_nearest_neighbours_pad_when_fewer_uavs_than_k():
    pos = np.array([[0.0, 0, 0], [3.0, 4.0, 0.0]])
    idx, dist, mask = nearest_neighbours(pos, 3, 100.0)
    assert idx.tolist() == [[1, -1, -1], [0, -1, -1]]
    assert dist[0, 0] == pytest.approx(5.0) and np.isinf(dist[0, 1])
    assert mask.tolist() == [[True, False, False], [True, False, False]]
    idx1, _, mask1 = nearest_neighbours(pos[:1], 2, 100.0)
    assert idx1.tolist() == [[-1, -1]] and not mask1.any()


# ----------------------------------------------------------------------------- observation
def _inputs(n_nodes=3):
    pos = np.array([[100.0, 200.0, 30.0], [110.0, 200.0, 30.0], [900.0, 900.0, 200.0], [100.0, 230.0, 30.0]])
    vel = np.array([[1.0, 0, 0], [0, 2.0, 0], [0, 0, 3.0], [4.0, 0, 0]])
    tgt = pos + np.array([[500.0, 0, 0], [0, 100.0, 0], [0, 0, -60.0], [0, 0, 0]])
    sinr = np.array([[10.0, 0.0, -5.0]] * 4)
    return ObservationInputs(
        pos_m=pos, vel_mps=vel, target_m=tgt, serving=np.array([0, 1, 2, 2]),
        wr_mbps=np.array([25.0, -5.0, 10.0, 0.0]), sinr_db=sinr, rsrp_dbm=sinr - 80.0,
        load=np.array([1, 1, 2]), quota=np.array([5, 5, 5]),
        alpha=np.tile([0.5, 0.3, 0.2], (4, 1)), directive=np.array([0, 1, 2, 0]),
    )


@pytest.mark.parametrize("use_numba", [True, False])
def test_observation_features_hand_computed(cfg, use_numba):
    from omegaconf import OmegaConf

    oc = OmegaConf.merge(cfg.env.observation, {"use_numba": use_numba, "node_rates": True,
                                               "target_boundary": False, "neighbour_approach": False,
                                               "primitive_clearance": False})  # K 4, range 50 m, ...
    b = ObservationBuilder(oc, [1000.0, 1000.0, 300.0], 3)
    b.set_rate_model(20e6, haps_index=2, haps_capacity_bps=100e6)
    x = _inputs()
    o = b.build(x)
    assert o.dtype == np.float32 and o.shape == (4, 6 + 4 + 7 * 4 + 4 + 6 + 3 + 3 + 3 + 3 + 3) == (4, b.obs_dim)
    names = b.feature_names()
    col = {nm: i for i, nm in enumerate(names)}
    # own state of UAV 0: 2 * 100 / 1000 - 1 = -0.8; 2 * 30 / 300 - 1 = -0.8; vx = 1 / 20
    assert o[0, col["x"]] == pytest.approx(-0.8) and o[0, col["z"]] == pytest.approx(-0.8)
    assert o[0, col["vx"]] == pytest.approx(0.05)
    # target: 500 m east of a 1000 m airspace = 0.5, distance / diagonal
    assert o[0, col["tx_rel"]] == pytest.approx(0.5)
    assert o[0, col["t_dist"]] == pytest.approx(500.0 / math.sqrt(1000**2 + 1000**2 + 300**2), rel=1e-6)
    # neighbours of UAV 0: UAV 1 at 10 m (first), UAV 3 at 30 m, UAV 2 out of range
    assert o[0, col["nb0_x"]] == pytest.approx(10.0 / 50.0)
    assert o[0, col["nb0_vx"]] == pytest.approx((0.0 - 1.0) / 20.0)
    assert o[0, col["nb0_vy"]] == pytest.approx(2.0 / 20.0)
    assert o[0, col["nb0_mask"]] == 1.0
    assert o[0, col["nb1_y"]] == pytest.approx(30.0 / 50.0) and o[0, col["nb1_mask"]] == 1.0
    assert all(o[0, col[f"nb2_{f}"]] == 0.0 for f in ("x", "y", "z", "vx", "vy", "vz", "mask"))
    # UAV 2 is alone: no neighbour within 50 m
    assert not any(o[2, col[f"nb{i}_mask"]] for i in range(4))
    # link: one-hot of serving, WR / 50
    assert o[1, col["serving_0"]] == 0 and o[1, col["serving_1"]] == 1 and o[1, col["serving_2"]] == 0
    assert o[1, col["wr"]] == pytest.approx(-0.1)
    # node measurements and loads
    assert o[0, col["sinr_0"]] == pytest.approx(10.0 / 30.0)
    assert o[0, col["rsrp_0"]] == pytest.approx((10.0 - 80.0 + 90.0) / 30.0)
    assert o[0, col["load_2"]] == pytest.approx(2 / 5)
    assert o[0, col["alpha_2"]] == pytest.approx(0.3)
    assert o[1, col["dir_offload"]] == 1.0 and o[2, col["dir_recall"]] == 1.0 and o[0, col["dir_idle"]] == 1.0
    # target_near: relative target / 20 m, clipped at 5 (UAV 0: 500 m east -> 5; UAV 2: 60 m down -> -3)
    assert o[0, col["tx_near"]] == 5.0 and o[2, col["tz_near"]] == pytest.approx(-3.0) and o[3, col["tx_near"]] == 0.0
    # node_rates of UAV 0 (serving node 0; loads 1, 1, 2; SINR 10, 0, -5 dB; 20 MHz; HAPS = node 2):
    # node 0 already counts it: 20 log2(11) = 69.2 Mbps; node 1 with it: 2 users, 20 / 2 log2(2) = 10 Mbps;
    # HAPS with it: 3 users, 20 / 3 log2(1 + 10^-0.5) = 2.64 Mbps (below 100 / 3); all / 50 Mbps
    assert o[0, col["rate_0"]] == pytest.approx(20 * math.log2(11) / 50, rel=1e-5)
    assert o[0, col["rate_1"]] == pytest.approx(10 / 50, rel=1e-5)
    assert o[0, col["rate_2"]] == pytest.approx(20 / 3 * math.log2(1 + 10**-0.5) / 50, rel=1e-5)
    # UAV 1 serves on node 1: node 0 is then shared by 2 -> 20 / 2 log2(11) = 34.6 Mbps
    assert o[1, col["rate_0"]] == pytest.approx(10 * math.log2(11) / 50, rel=1e-5)


@pytest.mark.parametrize("use_numba", [True, False])
def test_target_boundary_is_the_signed_distance_to_the_target_sphere(cfg, use_numba):
    from omegaconf import OmegaConf

    oc = OmegaConf.merge(cfg.env.observation, {"use_numba": use_numba, "target_boundary": True})
    b = ObservationBuilder(oc, [1000.0, 1000.0, 300.0], 3, target_radius_m=10.0)
    plain = ObservationBuilder(OmegaConf.merge(oc, {"target_boundary": False}), [1000.0, 1000.0, 300.0], 3)
    assert b.obs_dim == plain.obs_dim + 1 and "target_edge" in b.feature_names()
    x = _inputs()
    # UAV 0: 500 m away -> (500 - 10) / 2 clipped to 1 (not to clip = 5); UAV 3 at its target -> -1
    x.target_m[1] = x.pos_m[1] + np.array([6.0, 8.0, 0.0])  # 10 m: on the sphere -> 0
    x.target_m[2] = x.pos_m[2] + np.array([0.0, 0.0, -11.0])  # 11 m -> (11 - 10) / 2 = 0.5
    o = b.build(x)
    edge = o[:, b.feature_names().index("target_edge")]
    assert edge.tolist() == pytest.approx([1.0, 0.0, 0.5, -1.0])
    names = b.feature_names()
    kept = [names.index(nm) for nm in plain.feature_names()]
    np.testing.assert_array_equal(o[:, kept], plain.build(x))  # the other columns are unchanged


def test_node_rates_cap_the_haps_and_need_the_rate_model(cfg):
    from omegaconf import OmegaConf

    b = ObservationBuilder(OmegaConf.merge(cfg.env.observation, {"node_rates": True}), [1000.0, 1000.0, 300.0], 3)
    x = _inputs()
    with pytest.raises(ValueError, match="node_rates"):
        b.build(x)
    x.sinr_db = np.array([[10.0, 0.0, 40.0]] * 4)  # 20 / 3 log2(1 + 1e4) = 88.6 Mbps > 100 / 3 on the HAPS
    b.set_rate_model(20e6, haps_index=2, haps_capacity_bps=100e6)
    rate = b.node_rates_mbps(x)
    assert rate[0, 2] == pytest.approx(100 / 3)
    assert rate[2, 2] == pytest.approx(100 / 2)  # UAV 2 is on the HAPS already: 2 users with it


@pytest.mark.parametrize("use_numba", [True, False])
def test_observation_groups_switch_and_clip(cfg, use_numba):
    from omegaconf import OmegaConf

    oc = OmegaConf.merge(cfg.env.observation, {"neighbours": False, "node_measurements": False, "clip": 1.0,
                                               "use_numba": use_numba, "node_rates": True, "target_boundary": False,
                                               "neighbour_approach": False, "primitive_clearance": False})
    b = ObservationBuilder(oc, [1000.0, 1000.0, 300.0], 3)
    b.set_rate_model(20e6, haps_index=2, haps_capacity_bps=100e6)
    assert b.obs_dim == 6 + 4 + 4 + 3 + 3 + 3 + 3 + 3
    assert "nb0_x" not in b.feature_names()
    x = _inputs()
    x.vel_mps = x.vel_mps * 100.0  # 400 m/s / 20 = 20, clipped to 1
    o = b.build(x)
    assert o.max() <= 1.0 and o.min() >= -1.0
    assert o[3, 3] == 1.0
    off = OmegaConf.merge(oc, {k: False for k in ("own_state", "target", "link", "node_loads", "weights",
                                                   "haps_directive", "target_near", "node_rates")})
    with pytest.raises(ValueError, match="every feature group"):
        ObservationBuilder(off, [1000.0, 1000.0, 300.0], 3)


@pytest.mark.parametrize("m,k,attitude", [(1, 4, False), (3, 4, True), (30, 4, False), (40, 6, True), (300, 4, False)])
def test_compiled_observation_equals_numpy(cfg, m, k, attitude):
    from omegaconf import OmegaConf

    oc = OmegaConf.merge(cfg.env.observation, {"num_neighbours": k, "attitude": attitude, "node_rates": True,
                                                "target_boundary": True, "neighbour_approach": True,
                                                "primitive_clearance": True})
    b = ObservationBuilder(oc, [1000.0, 1000.0, 300.0], 5)
    b.set_rate_model(20e6, haps_index=4, haps_capacity_bps=100e6)
    rng = np.random.default_rng(m)
    q = rng.normal(size=(m, 4))
    x = ObservationInputs(
        pos_m=rng.uniform(0, [1000, 1000, 300], (m, 3)) * 0.1, vel_mps=rng.normal(0, 8, (m, 3)),
        target_m=rng.uniform(0, [1000, 1000, 300], (m, 3)), serving=rng.integers(0, 5, m),
        wr_mbps=rng.normal(10, 20, m), sinr_db=rng.normal(0, 15, (m, 5)), rsrp_dbm=rng.normal(-80, 20, (m, 5)),
        load=rng.integers(0, 9, 5), quota=np.full(5, 5), alpha=project_to_simplex(rng.uniform(0, 1, (m, 3))),
        directive=rng.integers(0, 3, m), quat_xyzw=q / np.linalg.norm(q, axis=1, keepdims=True),
        rates_rps=rng.normal(0, 5, (m, 3)),
    )
    x.sinr_db[0, 1] = -np.inf  # an unreachable node
    fast, ref = b.build(x), b.build_numpy(x)
    assert b._kernel is not None
    np.testing.assert_allclose(fast, ref, rtol=1e-6, atol=1e-6)
    # a subset of rows (the last observation of the flights that ended) is those rows, bit for bit
    rows = np.array([m - 1, 0] if m > 1 else [0])
    sub = b.build(x, rows=rows)
    assert sub.shape == (rows.size, b.obs_dim)
    np.testing.assert_array_equal(sub, fast[rows])
    np.testing.assert_array_equal(b.build(x, rows=np.zeros(0, dtype=np.int64)), np.zeros((0, b.obs_dim), np.float32))


# ----------------------------------------------------------------------------- rewards
def test_transport_reward_and_vector_hand_computed(cfg):
    rm = RewardModel(cfg.env.reward)  # lambda 0.1, d_scale 100 m, rho -100, wr_scale 20 Mbps
    dist = np.array([0.0, 50.0, 300.0])
    a_mot = np.array([[0.0] * 4, [0.5] * 4, [1.0, -1.0, 0.2, 0.0]])
    r = rm.transport(dist, a_mot)  # no previous distance / arrival flags: eq. 7 with d_scale
    expect = [1.0, math.exp(-0.5) - 0.1 * 1.0, math.exp(-3.0) - 0.1 * (1 + 1 + 0.04)]
    np.testing.assert_allclose(r, expect, rtol=1e-12)
    v = rm.vector(r, np.array([12.5, -5.0, 0.0]), np.array([0.0, 1.0, 0.0]))
    assert v.dtype == np.float32
    np.testing.assert_allclose(v, [[expect[0], 12.5 / 20, 0.0], [expect[1], -5.0 / 20, -100.0],
                                   [expect[2], 0.0, 0.0]], rtol=1e-6)


def test_progress_shaping_and_arrival_hand_computed(cfg):
    """w_p (d_prev - d) / 0.6 m per step plus 1 per step inside the target radius."""
    rm = RewardModel(cfg.env.reward)  # progress_weight 1, progress_scale 0.6 m, arrival 1
    prev = np.array([100.0, 100.0, 8.0])
    dist = np.array([99.4, 100.3, 7.7])  # cruise towards, drifting away, inside the 10 m radius
    r = rm.transport(dist, np.zeros((3, 4)), prev, dist <= 10.0)
    expect = [math.exp(-0.994) + 1.0, math.exp(-1.003) - 0.5, math.exp(-0.077) + 0.5 + 1.0]
    np.testing.assert_allclose(r, expect, rtol=1e-9)


def test_warning_zone_penalty_hand_computed(cfg):
    """Safety objective with the distance-only Warning zone (proximity_horizon_s = 0, penalty -10):
    rho_crash * crash - 10 * (1 - d_nn / (3 d_safe))+ with d_safe = 5 m."""
    from omegaconf import OmegaConf

    rm = RewardModel(OmegaConf.merge(cfg.env.reward, {"proximity_penalty": -10.0, "proximity_horizon_s": 0.0}))
    depth = rm.proximity(np.array([2.0, 5.0, 10.0, 15.0, 40.0, np.inf]), 5.0)
    np.testing.assert_allclose(depth, [1 - 2 / 15, 2 / 3, 1 / 3, 0.0, 0.0, 0.0])
    v = rm.vector(np.zeros(2), np.zeros(2), np.array([1.0, 0.0]), rm.proximity(np.array([4.0, 10.0]), 5.0))
    np.testing.assert_allclose(v[:, 2], [-100.0 - 10 * (1 - 4 / 15), -10 * (1 / 3)], rtol=1e-6)
    literal = RewardModel(compose(["env=paper_literal"]).env.reward)
    assert literal.vector(np.zeros(1), np.zeros(1), np.zeros(1), np.ones(1))[0, 2] == 0.0


def test_paper_literal_distance_scale():
    c = compose(["env=paper_literal"])
    rm = RewardModel(c.env.reward)
    assert rm.transport(np.array([2.0]), np.zeros((1, 4)))[0] == pytest.approx(math.exp(-2.0))


def test_crash_causes_configurable(cfg):
    from omegaconf import OmegaConf

    causes = {"separation": np.array([1, 0, 0], bool), "ground": np.array([0, 1, 0], bool),
              "out_of_bounds": np.array([0, 0, 1], bool)}
    assert RewardModel(cfg.env.reward).crash_flags(causes).tolist() == [1.0, 1.0, 1.0]
    only_sep = OmegaConf.merge(cfg.env.reward, {"crash_causes": ["separation"]})
    assert RewardModel(only_sep).crash_flags(causes).tolist() == [1.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="crash_causes"):
        RewardModel(OmegaConf.merge(cfg.env.reward, {"crash_causes": ["meteor"]}))


def test_alpha_on_the_simplex(cfg):
    rm = RewardModel(cfg.env.reward)
    np.testing.assert_allclose(rm.default_alpha, [1.0 / 1.3, 0.1 / 1.3, 0.2 / 1.3])
    with pytest.raises(ValueError, match="simplex"):
        check_simplex([1.0, 0.1, 0.2])
    with pytest.raises(ValueError, match="simplex"):
        check_simplex([1.2, -0.2, 0.0])
    np.testing.assert_allclose(project_to_simplex([2.0, 1.0, 1.0]), [0.5, 0.25, 0.25])
    r = np.array([[1.0, 10.0, -100.0], [0.5, 2.0, 0.0]])
    al = np.array([[0.2, 0.3, 0.5], [1.0, 0.0, 0.0]])
    np.testing.assert_allclose(scalarize(r, al), [0.2 + 3.0 - 50.0, 0.5])


def test_haps_reward_hand_computed_with_overload(cfg):
    rm = RewardModel(cfg.env.reward)  # eta = {1, 50}
    rate = np.array([10e6, 20e6, 5e6, 1e6, 4e6, 3e6, 2e6])
    load = np.array([7, 0, 0])  # node 0 over its quota of 5 by 2
    quota = np.array([5, 5, 5])
    assert rm.haps_reward(rate, load, quota) == pytest.approx(1.0 * 45.0 - 50.0 * 2)


# ----------------------------------------------------------------------------- metrics
def test_episode_accumulator_rows():
    acc = EpisodeAccumulator(2)
    alpha = np.array([[0.5, 0.25, 0.25], [1.0, 0.0, 0.0]])
    for t in range(4):
        acc.update(r_tran=np.array([0.5, 1.0]), wr_mbps=np.array([10.0, 20.0 - 5.0 * (t == 1)]),
                   rate_bps=np.array([10e6, 20e6]), handover=np.array([False, t == 1]),
                   scalar_reward=np.array([1.0, 2.0]), alpha=alpha, reached=np.array([False, t == 2]))
    causes = {"separation": np.array([False, True])}
    codes = crash_cause_codes(causes, 2)
    rows = acc.finish(np.array([1]), codes, np.array([False, False]), np.array([3.0, 4.0]), 12.5)
    r = rows[0]
    assert r["uav"] == 1 and r["survival_steps"] == 4 and r["sim_time_s"] == 12.5
    assert r["transport_reward"] == pytest.approx(4.0)
    assert r["comm_reward"] == pytest.approx((20 * 4 - 5) / 4)
    assert r["handovers"] == 1 and r["ho_prob"] == pytest.approx(0.25)
    assert r["collision"] == 1 and r["crash_cause"] == "separation" and r["truncated"] == 0
    assert r["reached_target"] == 1 and r["mean_rate_mbps"] == pytest.approx(20.0)
    assert r["final_dist_m"] == 4.0 and r["scalar_return"] == pytest.approx(8.0)
    assert (r["alpha_1"], r["alpha_2"], r["alpha_3"]) == (1.0, 0.0, 0.0)
    acc.reset([1])
    assert acc.steps.tolist() == [4, 0] and acc.handovers.tolist() == [0, 0]


def test_crash_cause_priority_separation_first():
    causes = {"separation": np.array([1, 0, 0, 0], bool), "ground": np.array([1, 1, 0, 0], bool),
              "out_of_bounds": np.array([0, 0, 1, 0], bool), "obstacle": np.zeros(4, bool),
              "flipped": np.zeros(4, bool)}
    assert crash_cause_codes(causes, 4).tolist() == [1, 2, 3, 0]


# ----------------------------------------------------------------------------- zones
def test_tbs_voronoi_zones_and_single_zone_without_tbs():
    tbs = np.array([[250.0, 250.0, 25.0], [750.0, 250.0, 25.0], [250.0, 750.0, 25.0], [750.0, 750.0, 25.0]])
    z = ZoneMap("tbs_voronoi", tbs, [1000, 1000, 300])
    pos = np.array([[100.0, 100.0, 200.0], [600.0, 100.0, 50.0], [100.0, 990.0, 10.0], [510.0, 510.0, 290.0]])
    assert z.num_zones == 4 and z.zone_of(pos).tolist() == [0, 1, 2, 3]
    assert z.zone_tbs.tolist() == [0, 1, 2, 3]
    assert z.counts(z.zone_of(pos)).tolist() == [1, 1, 1, 1]
    z0 = ZoneMap("tbs_voronoi", np.zeros((0, 3)), [1000, 1000, 300])
    assert z0.num_zones == 1 and z0.zone_of(pos).tolist() == [0, 0, 0, 0] and z0.zone_tbs.tolist() == [-1]


def test_grid_zones():
    tbs = np.array([[900.0, 100.0, 25.0]])
    z = ZoneMap("grid", tbs, [1000, 1000, 300], grid=(2, 2))
    pos = np.array([[100.0, 100.0, 50], [600.0, 100.0, 50], [100.0, 600.0, 50], [1000.0, 1000.0, 50]])
    assert z.zone_of(pos).tolist() == [0, 1, 2, 3]
    assert z.zone_tbs.tolist() == [0, 0, 0, 0]


# ----------------------------------------------------------------------------- HAPS directives
def _haps(cfg, zone_tbs=(0, 1)):
    # N = 3 nodes (TBS-1, TBS-2, HAPS), Q = 5 each; Offload keeps floor(0.8 * 5) = 4, Recall fills to 5
    return HapsDirectives(len(zone_tbs), np.array(zone_tbs), 3, np.array([5, 5, 5]), cfg.env.haps)


def test_offload_moves_the_weakest_excess_users_to_the_best_node_with_room(cfg):
    h = _haps(cfg)
    # 7 UAVs in zone 0 on TBS-1 (load 7 > keep 4) -> 3 weakest by SINR to TBS-1 move
    m = 9
    zone = np.array([0] * 7 + [1, 1])
    serving = np.array([0] * 7 + [1, 2])
    load = np.bincount(serving, minlength=3)
    sinr = np.zeros((m, 3))
    sinr[:7, 0] = [9.0, 1.0, 8.0, -2.0, 7.0, 3.0, 0.5]  # weakest three: UAV 3, 6, 1
    sinr[:7, 1] = [5.0, 5.0, 5.0, 5.0, 5.0, 5.0, -20.0]  # TBS-2 better than HAPS except for UAV 6
    sinr[:7, 2] = 0.0
    h.set(np.array([OFFLOAD, 0]))
    forced, forbidden = h.override(zone, serving, load, sinr)
    assert np.flatnonzero(forced >= 0).tolist() == [1, 3, 6]
    assert forced[1] == 1 and forced[3] == 1 and forced[6] == 2
    # zone-0 UAVs may not request the congested TBS-1 unless they are on it; zone 1 is Idle
    assert not forbidden[0, 0] and forbidden[:7, 1].sum() == 0
    assert not forbidden[7:].any()
    # a zone-0 UAV on the HAPS would be barred from TBS-1
    serving2 = serving.copy()
    serving2[2] = 2
    _, fb2 = h.override(zone, serving2, load, sinr)
    assert fb2[2, 0] and not fb2[2, 2]


def test_offload_without_room_goes_to_haps(cfg):
    h = _haps(cfg)
    zone = np.zeros(11, dtype=np.int64)
    serving = np.array([0] * 6 + [1] * 5)  # TBS-2 is full (5 = Q)
    load = np.bincount(serving, minlength=3)
    sinr = np.zeros((11, 3))
    sinr[:6, 0] = np.arange(6.0)
    sinr[:, 1] = 20.0  # better, but no room
    sinr[:, 2] = -10.0
    h.set(np.array([OFFLOAD, 0]))
    forced, _ = h.override(zone, serving, load, sinr)
    # TBS-1: 6 > 4 -> move 2 weakest (UAV 0, 1) to the HAPS; TBS-2: 5 > 4 -> its weakest (all tie: lowest index 6)
    assert forced[0] == 2 and forced[1] == 2 and (forced[2:6] == -1).all()
    assert forced[6] == 2 and (forced[7:] == -1).all()


def test_recall_returns_strongest_haps_users_while_home_tbs_has_room(cfg):
    h = _haps(cfg)
    zone = np.array([0, 0, 0, 0, 1, 1])
    serving = np.array([2, 2, 2, 0, 2, 1])  # home TBS-1 has 1 user -> room 5 - 1 = 4
    load = np.array([3, 1, 4])  # pretend other users load TBS-1 to 3 -> room 2
    sinr = np.zeros((6, 3))
    sinr[:3, 0] = [1.0, 9.0, 5.0]  # strongest two to TBS-1: UAV 1, 2
    h.set(np.array([RECALL, 0]))
    forced, forbidden = h.override(zone, serving, load, sinr)
    assert forced.tolist() == [-1, 0, 0, -1, -1, -1]
    assert forbidden[3, 2] and not forbidden[0, 2]  # zone-0 UAV on TBS-1 may not go to HAPS; HAPS users may stay
    assert not forbidden[4:].any()
    full = np.array([5, 1, 4])
    forced_full, forbidden_full = h.override(zone, serving, full, sinr)
    assert (forced_full == -1).all()  # no room: nobody is moved ...
    assert forbidden_full[3, 2] and not forbidden_full[0, 2]  # ... but the HAPS stays barred to UAV 3
    assert not forbidden_full[4:].any()


def test_recall_does_not_ping_pong_a_uav_that_asks_for_the_haps(cfg):
    """Closed loop: a zone UAV keeps requesting the HAPS under Recall; once recalled to the home
    TBS (which it fills up) it must stay there, not alternate HAPS / TBS every step."""
    h = _haps(cfg)
    zone = np.zeros(5, dtype=np.int64)
    serving = np.array([0, 0, 0, 0, 2])  # home TBS-1 has 4 of 5 places; UAV 4 is on the HAPS
    sinr = np.zeros((5, 3))
    h.set(np.array([RECALL, 0]))
    history = []
    for _ in range(6):
        load = np.bincount(serving, minlength=3)
        forced, forbidden = h.override(zone, serving, load, sinr)
        requested = serving.copy()
        requested[4] = 2  # UAV 4's policy always asks for the HAPS
        new = np.where(forced >= 0, forced, np.where(forbidden[np.arange(5), requested], serving, requested))
        history.append(int(new[4]))
        serving = new
    assert history == [0, 0, 0, 0, 0, 0]


def test_idle_and_invalid_directives(cfg):
    h = _haps(cfg)
    assert not h.active
    with pytest.raises(ValueError, match="one per zone"):
        h.set(np.array([1, 0, 0]))
    with pytest.raises(ValueError, match="Idle"):
        h.set(np.array([3, 0]))


def test_meta_observation_contents():
    mo = meta_observation(node_names=["TBS-1", "TBS-2", "HAPS"], load=np.array([6, 1, 2]), quota=np.array([5, 5, 5]),
                          haps_backhaul_bps=40e6, haps_capacity_bps=100e6, throughput_bps=90e6,
                          zone_of_uav=np.array([0, 0, 0, 0, 0, 0, 1, 1, 1]),
                          serving=np.array([0, 0, 0, 0, 0, 2, 0, 1, 2]), num_zones=2,
                          zone_names=["a", "b"], zone_tbs=np.array([0, 1]), directives=np.array([1, 0]))
    assert mo["overload"].tolist() == [1, 0, 0]
    assert mo["uavs_per_zone"].tolist() == [6, 3]
    assert mo["zone_node_load"].tolist() == [[5, 0, 1], [1, 1, 1]]
    assert mo["haps_backhaul_fraction"] == pytest.approx(0.4)
    np.testing.assert_allclose(mo["vector"], [1.2, 0.2, 0.4, 0.4, 6 / 9, 3 / 9, 0, 1, 0, 1, 0, 0], rtol=1e-6)
    assert mo["directive_names"] == ["Offload", "Idle"]
