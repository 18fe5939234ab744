"""What Fig. 3c can show: the mean rate of M UAVs under two fixed association rules, per B and
radio regime, from the radio model alone (no learning). docs/modeling/radio.md, "Fig. 3c".

- ``as_attached``: the association the network gives at spawn (``radio.initial_attach``,
  default ``rsrp_with_room``: the HAPS has the strongest RSRP everywhere, so it takes its Q_c = 5
  first and the rest go to TBSs) and keeps.
- ``haps_emptied``: when the TBSs can hold every UAV (B Q_c >= M), each UAV on its best-RSRP TBS
  with room and none on the HAPS, which then does not transmit (``interference_from=loaded``).

    python -c "from hetnet_uav.analysis.linkbudget import association_table as t; print(t())"
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pandas as pd


def _cfg(num_uavs: int, num_tbs: int, cross_tier: bool):
    from omegaconf import OmegaConf

    from hetnet_uav.config import compose, validate_config

    cfg = OmegaConf.merge(
        compose(),
        OmegaConf.from_dotlist(
            [
                f"scenario.num_uavs={num_uavs}",
                f"scenario.num_tbs={num_tbs}",
                f"radio.cross_tier_interference={str(cross_tier).lower()}",
            ]
        ),
    )
    validate_config(cfg)
    return cfg


def mean_rate_mbps(
    num_tbs: int,
    cross_tier: bool,
    num_uavs: int = 20,
    trials: int = 40,
    seed: int = 1,
    altitude_m: Sequence[float] = (100.0, 140.0),
) -> dict:
    """Mean rate over UAVs and ``trials`` random placements (uniform over the area and the
    altitude band) of ``as_attached`` and ``haps_emptied`` (NaN when B Q_c < M) [Mbit/s], after
    the handover outage has passed (rates, no handover penalty)."""
    from hetnet_uav.radio import ITNTN

    cfg = _cfg(num_uavs, num_tbs, cross_tier)
    rng = np.random.default_rng(seed)
    quota = int(cfg.radio.tbs.quota)
    keep = -np.ones(num_uavs, dtype=np.int64)
    attached, emptied = [], []
    for trial in range(trials):
        net = ITNTN(cfg.radio, cfg.scenario, cfg.physics.dt_s, seed=trial)
        size = net.airspace_size_m
        pos = np.column_stack(
            [
                rng.uniform(0, size[0], num_uavs),
                rng.uniform(0, size[1], num_uavs),
                rng.uniform(altitude_m[0], altitude_m[1], num_uavs),
            ]
        )
        st = net.reset(pos)
        for _ in range(4):
            st = net.step(pos, keep)
        attached.append(st.rate_bps.mean() / 1e6)
        if num_tbs * quota >= num_uavs:
            rsrp = st.rsrp_dbm[:, :-1]
            load = np.zeros(num_tbs, dtype=int)
            forced = np.empty(num_uavs, dtype=np.int64)
            for m in np.argsort(-rsrp.max(axis=1)):  # strongest first, best TBS with room
                c = next(c for c in np.argsort(-rsrp[m]) if load[c] < quota)
                forced[m], load[c] = c, load[c] + 1
            net.set_override(forced=forced)
            for _ in range(6):  # past the handover outage
                st = net.step(pos, keep)
            emptied.append(st.rate_bps.mean() / 1e6)
    return {
        "as_attached": float(np.mean(attached)),
        "haps_emptied": float(np.mean(emptied)) if emptied else np.nan,
    }


def association_table(
    tbs_values: Sequence[int] = tuple(range(9)), num_uavs: int = 20, trials: int = 40
) -> pd.DataFrame:
    """One row per B: the two rules' mean rates [Mbit/s] in both regimes."""
    rows = []
    for b in tbs_values:
        row = {"B": int(b)}
        for xt, tag in ((True, "shared"), (False, "separate")):
            r = mean_rate_mbps(int(b), xt, num_uavs, trials)
            row[f"{tag}_as_attached"], row[f"{tag}_haps_emptied"] = r["as_attached"], r["haps_emptied"]
        rows.append(row)
    return pd.DataFrame(rows).round(2)
