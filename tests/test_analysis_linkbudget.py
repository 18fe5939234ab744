"""Fig. 3c's link budget by hand against the radio code's SINR (docs/modeling/radio.md,
"Fig. 3c: why a same-carrier TBS gives a UAV no usable link").

One geometry: B = 4 (grid: masts at (250|750, 250|750, 25 m)), the HAPS at (500, 500, 20 km), one
UAV at 120 m right above TBS-1. Fading off, every link LoS (the best case for a TBS), every node
transmitting (``interference_from=all``). Numbers from Table I and conf/radio/itntn.yaml only.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from omegaconf import OmegaConf

from hetnet_uav.config import compose, validate_config
from hetnet_uav.radio import ITNTN

C = 299_792_458.0
NOISE_DBM = -174.0 + 10 * math.log10(20e6)  # -101.0 dBm


def fspl(d_m, f_hz):
    return 20 * math.log10(4 * math.pi * d_m * f_hz / C)


def tbs_gain(depression_deg):  # 3GPP vertical pattern, G_max 8 dBi, tilt 6 deg, 10 deg beamwidth, SLA 30 dB
    return 8.0 - min(12 * ((depression_deg - 6.0) / 10.0) ** 2, 30.0)


def mw(dbm):
    return 10 ** (dbm / 10)


def _net(num_uavs, num_tbs, cross_tier):
    cfg = OmegaConf.merge(
        compose(),
        OmegaConf.from_dotlist(
            [
                f"scenario.num_uavs={num_uavs}",
                f"scenario.num_tbs={num_tbs}",
                "radio.channel.fading=false",
                "radio.channel.los_model=always_los",
                "radio.interference_from=all",
                f"radio.cross_tier_interference={str(cross_tier).lower()}",
            ]
        ),
    )
    validate_config(cfg)
    return ITNTN(cfg.radio, cfg.scenario, cfg.physics.dt_s, seed=0)


def _hand_budget():
    uav = (250.0, 250.0, 120.0)
    rx = []
    for mast in ((250, 250), (750, 250), (250, 750), (750, 750)):
        horiz = math.dist(uav[:2], mast)
        dz = 120.0 - 25.0
        depression = -math.degrees(math.atan2(dz, horiz))  # the UAV is above the mast: negative
        rx.append(40.0 + tbs_gain(depression) - fspl(math.hypot(horiz, dz), 2.1e9))
    rx.append(40.0 + 30.0 - fspl(math.dist(uav, (500.0, 500.0, 20000.0)), 2.0e9))
    return uav, rx


def test_link_budget_above_a_tbs_matches_the_code():
    uav, rx = _hand_budget()
    # TBS-1 right below: side-lobe floor -22 dBi, 95 m of free space at 2.1 GHz
    assert rx[0] == pytest.approx(40.0 - 22.0 - fspl(95.0, 2.1e9)) and rx[0] == pytest.approx(
        -60.45, abs=0.01
    )
    assert rx[4] == pytest.approx(-54.44, abs=0.01)  # the HAPS: 6 dB stronger than the TBS right below
    assert tbs_gain(-math.degrees(math.atan2(95, 500 * math.sqrt(2)))) == pytest.approx(-14.36, abs=0.01)
    for cross_tier in (True, False):
        st = _net(1, 4, cross_tier).reset(np.array([uav]))
        np.testing.assert_allclose(st.rsrp_dbm[0], rx, atol=1e-6)
        tbs_i = sum(mw(r) for r in rx[1:4])
        i_tbs1 = tbs_i + (mw(rx[4]) if cross_tier else 0.0)
        i_haps = tbs_i + mw(rx[0]) if cross_tier else 0.0
        sinr_tbs1 = 10 * math.log10(mw(rx[0]) / (mw(NOISE_DBM) + i_tbs1))
        sinr_haps = 10 * math.log10(mw(rx[4]) / (mw(NOISE_DBM) + i_haps))
        assert st.sinr_db[0, 0] == pytest.approx(sinr_tbs1, abs=1e-6)
        assert st.sinr_db[0, 4] == pytest.approx(sinr_haps, abs=1e-6)
        if cross_tier:  # shared carrier: the best TBS link is at -6.2 dB, the HAPS link at +5.3 dB
            assert sinr_tbs1 == pytest.approx(-6.19, abs=0.01) and sinr_haps == pytest.approx(5.32, abs=0.01)
        else:  # separate carriers: +7.6 dB on TBS-1 (the other TBSs), +46.6 dB on the HAPS (noise only)
            assert sinr_tbs1 == pytest.approx(7.63, abs=0.01) and sinr_haps == pytest.approx(46.55, abs=0.01)


@pytest.mark.parametrize("num_tbs", [1, 4, 8])
def test_no_usable_same_carrier_tbs_link_anywhere_in_the_uav_band(num_tbs):
    """Shared carrier, HAPS transmitting: at 100-140 m no position of the area gets a TBS SINR
    above -3.9 dB, even with every TBS link in LoS (docs/modeling/radio.md)."""
    xs = np.arange(10.0, 1000.0, 40.0)
    gx, gy, gz = np.meshgrid(xs, xs, (100.0, 120.0, 140.0))
    pos = np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])
    st = _net(len(pos), num_tbs, True).reset(pos)
    assert st.sinr_db[:, :-1].max() < -3.9
    # the HAPS's RSRP is the strongest at every position: -54.4 dBm against at most -58.4 dBm
    assert (st.rsrp_dbm[:, -1] > st.rsrp_dbm[:, :-1].max(axis=1) + 3.9).all()


def test_shared_carrier_rate_is_the_haps_cap_unless_the_haps_is_emptied():
    """Shared carrier, M = 20: as attached every UAV averages ~100 Mbps / 20 (the HAPS cap) at any
    B; with B = 4 TBSs holding all 20 UAVs and the HAPS silent, the TBS links come back."""
    from hetnet_uav.analysis.linkbudget import mean_rate_mbps

    b0 = mean_rate_mbps(0, True, trials=3)
    assert b0["as_attached"] == pytest.approx(5.0, abs=1e-6) and np.isnan(b0["haps_emptied"])
    b4 = mean_rate_mbps(4, True, trials=3)
    assert 4.5 < b4["as_attached"] < 5.5 and b4["haps_emptied"] > 3 * b4["as_attached"]
    sep = mean_rate_mbps(4, False, trials=3)
    assert sep["as_attached"] > 3 * b4["as_attached"]
