"""Radio layer: the ITNTN (SINR, rates, sharing, HAPS cap, quotas, admission, handover, errors).

Deterministic tests switch fading off and force LoS (``radio.channel.fading=false``,
``radio.channel.los_model=always_los``) so every received power is the closed-form link
budget P_c + G - FSPL(d), written out here independently of the code.
"""

import functools
import math

import numpy as np
import pytest
from omegaconf import OmegaConf

from hetnet_uav.config import compose, validate_config
from hetnet_uav.radio import ITNTN, tbs_positions_m

C = 299_792_458.0
# penalty-only handovers and best-SINR attachment: the numbers these tests derive by hand
DETERMINISTIC = ["radio.channel.fading=false", "radio.channel.los_model=always_los",
                 "radio.handover_interruption_s=0", "radio.initial_attach=best_sinr"]


@functools.lru_cache(maxsize=1)
def _base_cfg():
    return compose()


def _cfg(overrides):
    """The composed default tree with dotlist overrides merged in (one Hydra compose per run;
    the config layer's own tests cover composition and validation)."""
    cfg = OmegaConf.merge(_base_cfg(), OmegaConf.from_dotlist(list(overrides)))
    validate_config(cfg)
    return cfg


def make_net(num_uavs, num_tbs, overrides=(), seed=0):
    cfg = _cfg((f"scenario.num_uavs={num_uavs}", f"scenario.num_tbs={num_tbs}", *overrides))
    return ITNTN(cfg.radio, cfg.scenario, cfg.physics.dt_s, seed=seed)


def fspl_db(d_m, f_hz):
    return 20 * math.log10(4 * math.pi * d_m * f_hz / C)


def mw(dbm):
    return 10 ** (dbm / 10)


NOISE_DBM = -174.0 + 10 * math.log10(20e6)  # N_0 B_c over 20 MHz
TBS_GAIN_HORIZON_DBI = 8.0 - min(12 * ((0.0 - 6.0) / 10.0) ** 2, 30.0)  # UAV at mast height: 3.68 dBi


def haps_rx_dbm(uav):
    d = math.dist(uav, (500.0, 500.0, 20000.0))
    return 40.0 + 30.0 - fspl_db(d, 2.0e9)  # P_c + G_HAPS - FSPL at 2.0 GHz


def test_node_layouts_and_haps():
    net = make_net(3, 4)
    assert net.num_nodes == 5 and net.haps_index == 4
    assert net.node_names == ("TBS-1", "TBS-2", "TBS-3", "TBS-4", "HAPS")
    expected = [[250, 250, 25], [750, 250, 25], [250, 750, 25], [750, 750, 25], [500, 500, 20000]]
    assert np.allclose(net.node_pos_m, expected)
    assert np.array_equal(net.quota, [5, 5, 5, 5, 5])
    ring = tbs_positions_m("ring", 4, [1000, 1000, 300], 25.0, ring_radius_fraction=0.6)
    assert np.allclose(np.hypot(ring[:, 0] - 500, ring[:, 1] - 500), 0.6 * 500)
    rnd = [tbs_positions_m("random", 6, [1000, 1000, 300], 25.0, np.random.default_rng(s)) for s in (7, 7, 8)]
    assert np.array_equal(rnd[0], rnd[1]) and not np.array_equal(rnd[0], rnd[2])
    assert np.all((rnd[0][:, :2] >= 0) & (rnd[0][:, :2] <= 1000)) and np.all(rnd[0][:, 2] == 25.0)
    assert tbs_positions_m("grid", 0, [1000, 1000, 300], 25.0).shape == (0, 3)


def test_snr_and_rate_of_a_single_node_without_interference():
    net = make_net(1, 1, DETERMINISTIC)  # one TBS at (500, 500, 25), plus the HAPS
    uav = (500.0, 800.0, 25.0)  # 300 m away at mast height
    net.reset(np.array([uav]))
    state = net.step(np.array([uav]), np.array([0]))
    rx_dbm = 40.0 + TBS_GAIN_HORIZON_DBI - fspl_db(300.0, 2.1e9)
    snr_db = rx_dbm - NOISE_DBM
    assert state.rsrp_dbm[0, 0] == pytest.approx(rx_dbm, abs=1e-6)
    assert state.sinr_db[0, 0] == pytest.approx(snr_db, abs=1e-6)  # only node of its tier: SINR = SNR
    assert state.serving[0] == 0
    assert state.rate_bps[0] == pytest.approx(20e6 * math.log2(1 + 10 ** (snr_db / 10)), rel=1e-9)
    assert state.sinr_db[0, 1] == pytest.approx(haps_rx_dbm(uav) - NOISE_DBM, abs=1e-6)


def test_rate_of_known_sinr_with_equal_sharing():
    net = make_net(3, 1, DETERMINISTIC)
    pos = np.array([[500.0, 800.0, 25.0], [500.0, 300.0, 25.0], [900.0, 500.0, 25.0]])
    net.reset(pos)
    state = net.step(pos, np.array([0, 0, 0]))
    sinr = 10 ** (state.sinr_db[:, 0] / 10)
    assert np.allclose(state.rate_bps, 20e6 / 3 * np.log2(1 + sinr), rtol=1e-12)  # B_c / n_c shares
    full = make_net(3, 1, DETERMINISTIC + ["radio.bandwidth_sharing=full"])
    full.reset(pos)
    assert np.allclose(full.step(pos, np.array([0, 0, 0])).rate_bps, 20e6 * np.log2(1 + sinr), rtol=1e-12)


@pytest.mark.parametrize("cross_tier", [False, True])
def test_interference_sum_two_cochannel_tbs(cross_tier):
    overrides = DETERMINISTIC + [f"radio.cross_tier_interference={str(cross_tier).lower()}",
                                 "radio.interference_from=all"]  # full buffer: every node transmits
    net = make_net(1, 2, overrides)  # TBSs at (250, 500, 25) and (750, 500, 25)
    assert np.allclose(net.node_pos_m[:2], [[250, 500, 25], [750, 500, 25]])
    uav = (400.0, 500.0, 25.0)
    state = net.reset(np.array([uav]))
    p1 = mw(40.0 + TBS_GAIN_HORIZON_DBI - fspl_db(150.0, 2.1e9))
    p2 = mw(40.0 + TBS_GAIN_HORIZON_DBI - fspl_db(350.0, 2.1e9))
    ph = mw(haps_rx_dbm(uav))
    n = mw(NOISE_DBM)
    cross = ph if cross_tier else 0.0
    assert state.sinr_db[0, 0] == pytest.approx(10 * math.log10(p1 / (n + p2 + cross)), abs=1e-6)
    assert state.sinr_db[0, 1] == pytest.approx(10 * math.log10(p2 / (n + p1 + cross)), abs=1e-6)
    haps_i = (p1 + p2) if cross_tier else 0.0
    assert state.sinr_db[0, 2] == pytest.approx(10 * math.log10(ph / (n + haps_i)), abs=1e-6)


def test_interference_only_from_loaded_nodes():
    net = make_net(2, 2, DETERMINISTIC + ["radio.interference_from=loaded"])
    uav = np.array([[400.0, 500.0, 25.0], [900.0, 500.0, 25.0]])
    net.reset(uav)
    p1 = mw(40.0 + TBS_GAIN_HORIZON_DBI - fspl_db(150.0, 2.1e9))
    p2 = mw(40.0 + TBS_GAIN_HORIZON_DBI - fspl_db(350.0, 2.1e9))
    state = net.step(uav, np.array([0, 2]))  # TBS-2 serves nobody: it does not transmit
    assert state.sinr_db[0, 0] == pytest.approx(10 * math.log10(p1 / mw(NOISE_DBM)), abs=1e-6)
    state = net.step(uav, np.array([0, 1]))  # now UAV 1 is on TBS-2: it interferes with UAV 0
    assert state.sinr_db[0, 0] == pytest.approx(10 * math.log10(p1 / (mw(NOISE_DBM) + p2)), abs=1e-6)


def test_haps_backhaul_cap_never_exceeded():
    net = make_net(20, 0, seed=3)  # HAPS only, fading and LoS chain on
    rng = np.random.default_rng(0)
    pos = rng.uniform([0, 0, 50], [1000, 1000, 250], (20, 3))
    state = net.reset(pos)
    for _ in range(30):
        pos = np.clip(pos + rng.normal(0, 1, pos.shape), 0, [1000, 1000, 300])
        state = net.step(pos, np.zeros(20, dtype=int))
        # uncapped eq. (2) rate with 20 equal shares, then proportional scaling to C_max = 100 Mbps
        uncapped = 20e6 / 20 * np.log2(1 + 10 ** (state.sinr_db[:, 0] / 10))
        assert uncapped.sum() > 100e6  # the cap binds (SNR ~ 46 dB, 20 MHz)
        assert state.rate_bps.sum() <= 100e6 * (1 + 1e-12)  # float rounding only
        assert np.allclose(state.rate_bps, uncapped * 100e6 / uncapped.sum(), rtol=1e-9)
        assert state.haps_backhaul_bps == pytest.approx(100e6)
        assert state.haps_demand_bps == pytest.approx(uncapped.sum())


def test_cap_scales_only_haps_users():
    net = make_net(12, 1, DETERMINISTIC)
    pos = np.column_stack([np.linspace(100, 900, 12), np.full(12, 300.0), np.full(12, 25.0)])
    net.reset(pos)
    req = np.array([1] * 10 + [0] * 2)
    state = net.step(pos, req)
    sinr = 10 ** (state.sinr_db / 10)
    haps = 20e6 / 10 * np.log2(1 + sinr[:10, 1])
    assert state.rate_bps[:10].sum() == pytest.approx(min(100e6, haps.sum()), rel=1e-9)
    assert np.allclose(state.rate_bps[10:], 20e6 / 2 * np.log2(1 + sinr[10:, 0]), rtol=1e-12)


def test_quota_overload_counted_soft_admission():
    net = make_net(8, 1, DETERMINISTIC)
    pos = np.column_stack([np.linspace(300, 700, 8), np.full(8, 200.0), np.full(8, 25.0)])
    net.reset(pos)
    for step in range(1, 4):
        state = net.step(pos, np.zeros(8, dtype=int))
        assert state.load.tolist() == [8, 0]
        assert state.overload.tolist() == [8 - 5, 0]  # max(0, n_c - Q_c)
        assert net.counters.node_overload_steps.tolist() == [step, 0]
        assert net.counters.node_overload_uav_steps.tolist() == [3 * step, 0]


def test_hard_admission_refuses_handover_into_full_node():
    net = make_net(7, 1, DETERMINISTIC + ["radio.admission=hard"])
    # all at mast height, distinct distances to the TBS at (500, 500): 100, 150, ..., 400 m
    pos = np.column_stack([500 + 50 * np.arange(2, 9), np.full(7, 500.0), np.full(7, 25.0)])
    state = net.reset(pos)
    haps = net.haps_index
    state = net.step(pos, np.full(7, haps))  # everybody on the HAPS first (quota 5: two refused)
    on_haps = state.serving == haps
    assert on_haps.sum() == 5 and np.array_equal(state.refused, ~on_haps)  # the others keep the TBS
    assert np.all(state.load <= 5)
    # every UAV now asks for the TBS; it has 5 - load free slots; strongest (closest) first
    before = state.serving.copy()
    free = 5 - int((before == 0).sum())
    movers = np.flatnonzero(before != 0)
    state = net.step(pos, np.zeros(7, dtype=int))
    admitted = movers[:free]  # the closest ones (rows are sorted by distance)
    refused = movers[free:]
    assert state.serving[admitted].tolist() == [0] * len(admitted)
    assert state.handover[admitted].all() and not state.handover[refused].any()
    assert state.refused[refused].all()
    assert state.serving[refused].tolist() == before[refused].tolist()  # they keep their link
    assert state.load[0] == 5
    assert np.all(state.wr_mbps[refused] == state.rate_bps[refused] * 1e-6)  # no penalty without handover


def test_hard_admission_single_refusal_keeps_link():
    net = make_net(6, 1, DETERMINISTIC + ["radio.admission=hard"])
    pos = np.column_stack([500 + 50 * np.arange(2, 8), np.full(6, 500.0), np.full(6, 25.0)])
    net.reset(pos)
    haps = net.haps_index
    first = net.step(pos, np.array([0, 0, 0, 0, 0, haps]))  # fill the TBS with UAVs 0-4, UAV 5 on the HAPS
    assert first.serving.tolist() == [0, 0, 0, 0, 0, haps]
    state = net.step(pos, np.array([-1, -1, -1, -1, -1, 0]))
    assert state.refused.tolist() == [False] * 5 + [True]
    assert state.serving[5] == haps and not state.handover[5]
    assert net.counters.uav_refused[5] == 1 and net.counters.node_refused[0] == 1
    soft = make_net(6, 1, DETERMINISTIC)
    soft.reset(pos)
    soft.step(pos, np.array([0, 0, 0, 0, 0, haps]))
    assert soft.step(pos, np.array([-1, -1, -1, -1, -1, 0])).load[0] == 6  # soft: admitted, overloaded


def test_hard_admission_initial_association_within_quota():
    net = make_net(8, 1, DETERMINISTIC + ["radio.admission=hard"])
    pos = np.column_stack([np.linspace(450, 550, 8), np.full(8, 480.0), np.full(8, 25.0)])
    state = net.reset(pos)
    assert np.all(state.load <= 5) and state.load.sum() == 8


@pytest.mark.parametrize("fading", [False, True])
def test_handover_penalty_exactly_on_switch_steps(fading):
    overrides = [] if fading else DETERMINISTIC
    net = make_net(2, 4, overrides, seed=5)
    pos = np.array([[300.0, 300.0, 100.0], [700.0, 600.0, 150.0]])
    state = net.reset(pos)
    requests = [[-1, -1], [0, 3], [0, 3], [-1, -1], [4, 3], [4, 1], [4, 1], [2, -1]]
    prev = state.serving.copy()
    count = np.zeros(2, dtype=int)
    for req in requests:
        state = net.step(pos, np.array(req))
        wanted = np.where(np.array(req) < 0, prev, req)
        switched = wanted != prev  # I_HO from the request sequence (soft admission grants all)
        assert np.array_equal(state.serving, wanted)
        assert np.array_equal(state.handover, switched)
        assert np.allclose(state.wr_mbps, state.rate_bps / 1e6 - 5.0 * switched, rtol=0, atol=1e-12)
        count += switched
        prev = state.serving.copy()
    assert count.sum() >= 4 and count.sum() <= 2 * (len(requests) - 3)  # both kinds of steps occurred
    assert net.counters.uav_handovers.tolist() == count.tolist()
    assert net.counters.node_handovers_in.sum() == net.counters.node_handovers_out.sum() == count.sum()


def test_handover_interruption_time_blanks_the_rate():
    pos = np.array([[300.0, 300.0, 100.0]])
    requests = [[-1], [0], [-1], [-1], [-1], [-1]]
    nets = [make_net(1, 4, [f"radio.handover_interruption_s={t}"], seed=9) for t in (0.0, 0.12)]
    rates = []
    for net in nets:
        net.reset(pos)
        if net.serving[0] == 0:
            requests[1] = [1]
        rates.append([net.step(pos, np.array(r)).rate_bps[0] for r in requests])
    ref, cut = np.array(rates[0]), np.array(rates[1])
    # 0.12 s outage at dt = 0.05 s: steps 1, 2 fully lost, step 3 loses 0.02 / 0.05 = 40 %
    expected = ref * np.array([1, 0, 0, 1 - 0.02 / 0.05, 1, 1])
    assert np.allclose(cut, expected, rtol=1e-12)


def test_haps_only_b0():
    net = make_net(4, 0)
    assert net.num_nodes == 1 and net.haps_index == 0 and net.node_names == ("HAPS",)
    pos = np.array([[10.0, 10.0, 60.0], [900.0, 100.0, 250.0], [500, 500, 100], [0, 1000, 300]])
    state = net.reset(pos)
    assert state.sinr_db.shape == (4, 1) and np.all(state.serving == 0)
    state = net.step(pos, np.array([0, -1, 0, 0]))
    assert not state.handover.any() and np.all(np.isfinite(state.rate_bps)) and np.all(state.rate_bps > 0)
    with pytest.raises(ValueError, match=r"requested\[1\] = 1"):
        net.step(pos, np.array([0, 1, 0, 0]))


def test_bad_positions_raise_naming_the_uav():
    net = make_net(4, 2)
    pos = np.array([[10.0, 10.0, 60.0], [900.0, 100.0, 250.0], [500, 500, 100], [20, 30, 40]])
    net.reset(pos)
    bad = pos.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match=r"pos_m\[3\].*not finite.*UAV 3"):
        net.step(bad, np.full(4, -1))
    bad = pos.copy()
    bad[2, 2] = 301.0
    with pytest.raises(ValueError, match=r"pos_m\[2\].*outside the airspace.*UAV 2.*z = 301.0 > 300.0"):
        net.step(bad, np.full(4, -1))
    bad = pos.copy()
    bad[1, 0] = -0.5
    with pytest.raises(ValueError, match=r"pos_m\[1\].*x = -0.5 < 0.0"):
        net.reset(bad)
    with pytest.raises(ValueError, match=r"shape \(4, 3\)"):
        net.step(pos[:3], np.full(3, -1))
    clip = make_net(4, 2, ["radio.out_of_airspace=clip"])
    bad = pos.copy()
    bad[2, 2] = 320.0
    clip.reset(bad)
    assert np.all(np.isfinite(clip.step(bad, np.full(4, -1)).rate_bps))


def test_override_forced_and_forbidden():
    net = make_net(3, 4, DETERMINISTIC)
    pos = np.array([[250.0, 250.0, 80.0], [750.0, 250.0, 80.0], [500.0, 500.0, 200.0]])
    state = net.reset(pos)
    start = state.serving.copy()
    forbidden = np.zeros((3, 5), dtype=bool)
    forbidden[0, 3] = True
    net.set_override(forced=np.array([-1, 2, -1]), forbidden=forbidden)
    state = net.step(pos, np.array([3, 0, -1]))
    assert state.serving[0] == start[0] and state.refused[0]  # forbidden target: request refused
    assert state.serving[1] == 2  # forced beats its own request
    assert state.serving[2] == start[2] and not state.refused[2]
    net.set_override(None, None)
    state = net.step(pos, np.array([3, -1, -1]))
    assert state.serving[0] == 3 and state.handover[0]
    with pytest.raises(ValueError, match="forced"):
        net.set_override(forced=np.array([0, 5, 0]))


def test_reset_uavs_attaches_best_node_and_clears_counters():
    net = make_net(3, 4, DETERMINISTIC + ["radio.interference_from=all"])
    pos = np.array([[250.0, 250.0, 80.0], [750.0, 250.0, 80.0], [500.0, 500.0, 200.0]])
    net.reset(pos)
    net.step(pos, np.array([3, 2, 1]))
    assert net.counters.uav_handovers.sum() > 0
    new = pos.copy()
    new[1] = [740.0, 760.0, 30.0]
    state = net.reset_uavs([1], new)
    assert net.counters.uav_handovers[1] == 0 and net.counters.uav_steps[1] == 0
    assert state.serving[1] == int(np.argmax(state.sinr_db[1]))  # all nodes loaded here: same SINR
    assert not state.handover[1] and state.wr_mbps[1] == pytest.approx(state.rate_bps[1] * 1e-6)
    assert state.handover[0] == (state.serving[0] == 3)  # others keep this step's flags


@pytest.mark.parametrize("fading", [True, False])
def test_reset_uavs_recomputes_only_the_respawned_rows(fading):
    """Others unmoved: only the respawned rows get new channels (same state as recomputing all)."""
    over = [] if fading else ["radio.channel.fading=false"]
    fast, full = make_net(40, 4, over, seed=3), make_net(40, 4, over, seed=3)
    rng = np.random.default_rng(2)
    pos = rng.uniform([0, 0, 50], [1000, 1000, 250], (40, 3))
    for net in (fast, full):
        net.reset(pos)
        net.step(pos, np.full(40, -1))
    before = fast.last.rsrp_dbm.copy()
    new = pos.copy()
    new[[4, 17]] = [[10.0, 20.0, 60.0], [990.0, 980.0, 240.0]]
    full._rx_mw = None  # forces the recompute of every row
    a, b = fast.reset_uavs([4, 17], new), full.reset_uavs([4, 17], new)
    for name in ("serving", "handover", "refused", "load"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    for name in ("sinr_db", "rsrp_dbm", "rate_bps", "wr_mbps"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-9, atol=1e-9)
    others = np.setdiff1d(np.arange(40), [4, 17])
    assert np.array_equal(a.rsrp_dbm[others], before[others])  # unmoved rows: this step's values, bit for bit
    assert not np.allclose(a.rsrp_dbm[[4, 17]], before[[4, 17]])
    np.testing.assert_array_equal(fast.last.rsrp_dbm, a.rsrp_dbm)


def test_reproducible_with_seed():
    def run(seed):
        net = make_net(5, 4, seed=seed)
        rng = np.random.default_rng(1)
        pos = rng.uniform([0, 0, 50], [1000, 1000, 250], (5, 3))
        out = [net.reset(pos).rate_bps]
        for _ in range(10):
            out.append(net.step(pos, rng.integers(-1, 5, 5)).rate_bps)
        return np.array(out)

    assert np.array_equal(run(11), run(11))
    assert not np.array_equal(run(11), run(12))


@pytest.mark.parametrize("extra", [
    [],
    ["radio.admission=hard", "radio.interference_from=loaded", "radio.handover_interruption_s=0.12",
     "radio.cross_tier_interference=true"],
    ["scenario.num_tbs=0"],
])
def test_numba_kernels_match_numpy_reference(extra):
    def run(use_numba):
        net = make_net(12, 4, [f"radio.use_numba={use_numba}", *extra], seed=4)
        rng = np.random.default_rng(0)
        pos = rng.uniform([0, 0, 50], [1000, 1000, 250], (12, 3))
        out = [net.reset(pos)]
        for t in range(40):
            pos = np.clip(pos + rng.normal(0, 2, pos.shape), 0, [1000, 1000, 300])
            if t == 10:  # the HAPS-directive hook on both paths
                net.set_override(rng.integers(-1, net.num_nodes, 12), rng.random((12, net.num_nodes)) < 0.3)
            if t == 25:
                net.set_override(None, None)
            out.append(net.step(pos, rng.integers(-1, net.num_nodes, 12)))
            if t == 30:
                out.append(net.reset_uavs([1, 7], pos))
        return out, net.counters

    (a, ca), (b, cb) = run(True), run(False)
    for x, y in zip(a, b):
        for f in ("serving", "handover", "refused", "load", "overload"):
            assert np.array_equal(getattr(x, f), getattr(y, f)), f
        for f in ("sinr_db", "rsrp_dbm", "rate_bps", "wr_mbps"):
            assert np.allclose(getattr(x, f), getattr(y, f), rtol=1e-9, atol=1e-9), f
    for f in ("uav_steps", "uav_handovers", "uav_refused", "node_handovers_in", "node_handovers_out",
              "node_refused", "node_overload_steps", "node_overload_uav_steps"):
        assert np.array_equal(getattr(ca, f), getattr(cb, f)), f


@pytest.mark.parametrize("use_numba", [True, False])
def test_los_state_decorrelates_when_moving_even_with_in_place_positions(use_numba):
    # elevation ~ 24-27 deg seen from the TBS at (500, 500, 25) -> P_LoS ~ 0.5-0.6 (urban a, b);
    # d_corr = 0.01 m -> every 1 m move redraws the LoS state
    net = make_net(1, 1, ["radio.channel.fading=false", "radio.channel.los_decorrelation_m=0.01",
                          f"radio.use_numba={use_numba}"], seed=2)
    pos = np.array([[100.0, 200.0, 250.0]])
    net.reset(pos)
    rsrp = []
    for _ in range(60):
        pos[0, 0] += 1.0  # the caller updates its array in place, as a simulator would
        rsrp.append(net.step(pos, np.array([-1])).rsrp_dbm[0, 0])
    jumps = np.abs(np.diff(rsrp)) > 10.0  # LoS <-> NLoS: (3.5 - 2) * 10 log10(~550 m) ~ 41 dB
    assert jumps.sum() >= 10  # expected ~ 59 * 2 p (1 - p) ~ 28
    hover = make_net(1, 1, ["radio.channel.fading=false", "radio.channel.los_decorrelation_m=0.01"], seed=2)
    pos = np.array([[100.0, 200.0, 250.0]])
    hover.reset(pos)
    still = [hover.step(pos, np.array([-1])).rsrp_dbm[0, 0] for _ in range(30)]
    assert np.ptp(still) == 0.0  # a hovering UAV keeps its LoS state


def test_bench_records_format():
    from hetnet_uav.radio.bench import run

    records = run(num_uavs=(3,), steps=20, backends=("numba", "numpy"))
    assert {r["backend"] for r in records} == {"numba", "numpy"}
    for r in records:
        assert set(r) == {"bench", "backend", "num_uavs", "value", "unit"}
        assert r["num_uavs"] == 3 and r["value"] > 0
    with pytest.raises(ValueError, match="backend"):
        run(num_uavs=(3,), steps=5, backends=("gpu",))


def test_grid_and_ring_edge_layouts():
    # B = 3: two columns, rows of 2 and 1; each row centred in equal cells
    grid3 = tbs_positions_m("grid", 3, [1000, 600, 300], 30.0)
    assert np.allclose(grid3, [[250, 150, 30], [750, 150, 30], [500, 450, 30]])
    assert np.allclose(tbs_positions_m("ring", 1, [1000, 1000, 300], 25.0), [[500, 500, 25]])


def test_hard_admission_respawn_and_forced_respect_quota():
    net = make_net(7, 1, DETERMINISTIC + ["radio.admission=hard"])
    pos = np.column_stack([500 + 10 * np.arange(1, 8), np.full(7, 500.0), np.full(7, 200.0)])
    net.reset(pos)
    haps = net.haps_index
    wanted = np.array([0, 0, 0, 0, 0, haps, haps])
    for _ in range(3):  # slots freed by leavers open one step later, so a swap takes a few steps
        state = net.step(pos, wanted)
        assert np.all(state.load <= 5)
    assert state.serving.tolist() == wanted.tolist()
    net.set_override(forced=np.array([-1, -1, -1, -1, -1, 0, -1]))  # forced into the full TBS
    state = net.step(pos, np.full(7, -1))
    assert state.serving[5] == haps and state.refused[5] and not state.handover[5]
    net.set_override(None, None)
    # UAV 6 respawns right above the (full) TBS: it must not push the TBS over its quota
    new = pos.copy()
    new[6] = [500.0, 500.0, 60.0]
    state = net.reset_uavs([6], new)
    assert state.load[0] == 5 and state.serving[6] == haps


def test_initial_attach_best_rsrp_among_nodes_with_room():
    """Cell selection at spawn (quota 5 per node): no node over its quota; a UAV is on its
    best-RSRP node unless that node is full, and then every UAV admitted there has a
    stronger RSRP to it than the displaced one; it takes its best node with room."""
    over = ["radio.channel.fading=false", "radio.channel.los_model=always_los", "radio.initial_attach=rsrp_with_room"]
    net = make_net(12, 2, over)
    rng = np.random.default_rng(4)
    pos = np.column_stack([rng.uniform(100, 900, 12), rng.uniform(100, 900, 12), rng.uniform(30, 150, 12)])
    state = net.reset(pos)
    load = np.bincount(state.serving, minlength=net.num_nodes)
    assert (load <= net.quota).all() and load.sum() == 12, load
    rsrp = state.rsrp_dbm
    displaced = 0
    for m in range(12):
        order = np.argsort(-rsrp[m])
        c = int(state.serving[m])
        for better in order[: int(np.flatnonzero(order == c)[0])]:  # every node it prefers to c is full
            assert load[better] == net.quota[better]
            assert (rsrp[state.serving == better, better] >= rsrp[m, better]).all()
            displaced += 1
    assert displaced > 0  # 12 UAVs, one node preferred by more than 5: the rule was exercised
    # best_sinr ignores the quotas (soft admission): some node ends up over its quota
    old = make_net(12, 2, over[:2] + ["radio.initial_attach=best_sinr"]).reset(pos)
    assert np.bincount(old.serving).max() > 5


def test_handover_interruption_makes_wr_negative():
    """radio.handover_interruption_s = one control step: the handover step has no rate, so
    WR = 0 - gamma = -5 Mbps (the paper's "Hand-over" zone, WR < 0)."""
    net = make_net(2, 2, ["radio.channel.fading=false", "radio.channel.los_model=always_los",
                          "radio.handover_interruption_s=0.05"])
    pos = np.array([[300.0, 500.0, 60.0], [700.0, 500.0, 60.0]])
    s0 = net.reset(pos)
    other = (s0.serving + 1) % net.num_nodes
    s1 = net.step(pos, np.array([other[0], -1]))
    assert s1.handover[0] and s1.rate_bps[0] == 0.0 and s1.wr_mbps[0] == pytest.approx(-5.0)
    s2 = net.step(pos, np.array([-1, -1]))
    assert s2.rate_bps[0] > 0 and s2.wr_mbps[0] == pytest.approx(s2.rate_bps[0] * 1e-6)


@pytest.mark.parametrize("seed", range(4))
def test_compiled_cell_selection_equals_the_numpy_rounds(seed):
    """``rsrp_with_room`` attach: the compiled rounds give the numpy rounds' nodes, with RSRP
    ties (rounded to 3 dB), nodes filling up mid-round and more UAVs than free slots."""
    rng = np.random.default_rng(seed)
    fast, ref = (make_net(40, 4, [f"radio.use_numba={u}"]) for u in (True, False))
    k = int(rng.integers(1, 40))
    rsrp = np.round(rng.uniform(-100, -60, (k, 5)) / 3) * 3
    load = rng.integers(0, 7, 5)  # quota 5: some nodes full or over
    got = fast._best_nodes(10 ** (rsrp / 10), load, rsrp)
    want = ref._best_nodes(10 ** (rsrp / 10), load, rsrp)
    np.testing.assert_array_equal(got, want)
    room = np.maximum(5 - load, 0)
    if k <= room.sum():  # everyone finds a node with room, and no node takes more than its room
        assert (np.bincount(got, minlength=5) <= room).all()


@pytest.mark.parametrize("extra", [[], ["radio.interference_from=all"], ["radio.cross_tier_interference=true"]])
def test_reset_uavs_reuses_unmoved_rows_to_the_bit(extra, monkeypatch):
    """After a respawn only the respawned rows' SINRs are recomputed (the others' powers and
    the transmitting nodes are unchanged): the state equals a full recomputation exactly,
    rates included (the loads changed)."""
    from hetnet_uav.radio import kernels as radio_kernels

    recomputed = []  # rows the kernel recomputed, per call
    sinr_rates = radio_kernels.sinr_rates

    def counting(*args):
        recomputed.append(int(np.count_nonzero(args[13])))
        return sinr_rates(*args)

    monkeypatch.setattr(radio_kernels, "sinr_rates", counting)

    def run(full):
        net = make_net(60, 4, extra, seed=3)
        rng = np.random.default_rng(1)
        pos = rng.uniform([0, 0, 50], [1000, 1000, 250], (60, 3))
        net.reset(pos)
        for _ in range(5):
            pos = np.clip(pos + rng.normal(0, 2, pos.shape), 0, [1000, 1000, 300])
            net.step(pos, rng.integers(-1, net.num_nodes, 60))
        pos = pos.copy()
        pos[[3, 17, 40]] = rng.uniform([0, 0, 50], [1000, 1000, 250], (3, 3))
        if full:
            net._se_cache = None  # nothing to reuse: every row recomputed
        return net.reset_uavs([3, 17, 40], pos)

    a = run(False)
    assert recomputed[-1] == 3  # the reuse path ran: only the 3 respawned rows
    b = run(True)
    assert recomputed[-1] == 60
    for f in ("serving", "load", "sinr_db", "rate_bps", "wr_mbps"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    assert a.throughput_bps == b.throughput_bps
