"""A verdict per claim of the paper's Sec. V, from a results set (or run directories).

Every comparison is between 95 % Student-t intervals over seeds (:func:`stats.mean_ci`):
*reproduced* when the intervals separate in the claimed direction, *not reproduced* when they
separate the other way (or a bound is missed beyond its interval), *not separable* when they
overlap or a side has fewer than two seeds. The numbers behind each verdict are printed with it.

- Fig. 3a: hier_llm overtakes DDQN during training (not ahead in the first third of the learning
  curve, ahead in the last third) and ends highest (evaluation transport reward at M = 20, B = 4
  above every other learned method).
- Fig. 3b: DDQN crashes early (its evaluation survival is below hier_llm's) and hier_llm
  survives near T_max (survival >= :data:`NEAR_T_MAX` of T_max).
- Fig. 3c (the paper's regime, :data:`figures.FIG3C_CROSS_TIER`): hier_llm's comm reward dips at
  B = 1-2 (below B = 0) and recovers (some B >= 3 above the dip); hier_llm highest (its comm
  reward averaged over the B grid, per seed, above every other learned method's).
- Fig. 3d: hier_llm has the lowest HO probability (averaged over the M grid, per seed) and the
  most stable one (smallest standard deviation over the M grid, per seed).
- Ablations: hier_llm above edge_only and above haps_only in transport reward at M = 20, B = 4.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import pandas as pd

from .aggregate import final_values, is_reference, method_label
from .convergence import run_bins
from .loading import RunRecord, RunSet
from .stats import mean_ci

REPRODUCED, NOT_REPRODUCED, NOT_SEPARABLE, NO_DATA = (
    "reproduced",
    "not reproduced",
    "not separable",
    "no data",
)
#: "near T_max": the fraction of T_max hier_llm's survival must reach.
NEAR_T_MAX = 0.9
LEARNED = ("hier_llm", "ddqn", "envelope", "edge_only", "haps_only")

Stat = Tuple[float, float, int]  # mean, 95 % half-width (NaN with n < 2), n


@dataclass
class Claim:
    figure: str
    claim: str
    verdict: str
    numbers: str


def _fmt(s: Stat, digits: int = 4) -> str:
    mean, half, n = s
    if n == 0 or not np.isfinite(mean):
        return "–"
    return (f"{mean:.{digits}g} ± {half:.2g}" if np.isfinite(half) else f"{mean:.{digits}g}") + f" (n={n})"


def compare(a: Stat, b: Stat) -> str:
    """``above`` / ``below`` when a's interval lies wholly above / below b's, else ``overlap``
    (also when a side has no interval)."""
    (ma, ha, na), (mb, hb, nb) = a, b
    if na < 2 or nb < 2 or not (np.isfinite(ha) and np.isfinite(hb)):
        return "overlap"
    if ma - ha > mb + hb:
        return "above"
    if ma + ha < mb - hb:
        return "below"
    return "overlap"


def _verdict_higher(a: Stat, b: Stat) -> str:
    if a[2] == 0 or b[2] == 0:
        return NO_DATA
    return {"above": REPRODUCED, "below": NOT_REPRODUCED}.get(compare(a, b), NOT_SEPARABLE)


def _combine(verdicts: Sequence[str]) -> str:
    """All parts reproduced -> reproduced; any part refuted -> not reproduced; else the weakest."""
    if not verdicts or NO_DATA in verdicts:
        return NO_DATA
    if NOT_REPRODUCED in verdicts:
        return NOT_REPRODUCED
    if all(v == REPRODUCED for v in verdicts):
        return REPRODUCED
    return NOT_SEPARABLE


class _Data:
    """Per-seed values of the complete runs, by method and setting."""

    def __init__(self, runs: Sequence[RunRecord]):
        self.runs = list(runs)

    def select(
        self,
        method: str,
        num_uavs: Optional[int] = None,
        num_tbs: Optional[int] = None,
        cross_tier: Optional[bool] = None,
    ) -> List[RunRecord]:
        return [
            r
            for r in self.runs
            if r.method == method
            and (num_uavs is None or r.num_uavs == num_uavs)
            and (num_tbs is None or r.num_tbs == num_tbs)
            and (cross_tier is None or r.cross_tier is None or r.cross_tier == cross_tier)
        ]

    def final(self, method: str, metric: str, m: int, b: int, xt: Optional[bool]) -> Stat:
        fv = final_values(self.select(method, m, b, xt), metric)
        return mean_ci(fv["value"].to_numpy()) if len(fv) else (math.nan, math.nan, 0)

    def grid_per_seed(
        self, method: str, metric: str, fixed: str, value: int, xt: Optional[bool], how: str = "mean"
    ) -> Tuple[Stat, pd.DataFrame]:
        """Per seed, the mean (or std) of ``metric`` over the swept grid; and the per-point table."""
        sel = [r for r in self.select(method, cross_tier=xt) if getattr(r, fixed) == value]
        fv = final_values(sel, metric)
        if fv.empty:
            return (math.nan, math.nan, 0), fv
        per_seed = fv.groupby("seed")["value"].agg("std" if how == "std" else "mean")
        return mean_ci(per_seed.to_numpy()), fv

    def curve_third(self, method: str, metric: str, m: int, b: int, xt: Optional[bool], third: int) -> Stat:
        """Per seed, the mean of the learning-curve bins in the given third (0, 1, 2) of training."""
        vals = []
        for r in self.select(method, m, b, xt):
            bins = run_bins(r)
            col = f"{metric}_mean"
            if bins.empty or col not in bins.columns:
                continue
            p = bins["progress"].to_numpy(dtype=float)
            sel = bins[(p >= third / 3.0) & (p < (third + 1) / 3.0) & (bins["count"] > 0)][col]
            if sel.notna().any():
                vals.append(float(sel.mean()))
        return mean_ci(vals) if vals else (math.nan, math.nan, 0)


def paper_claims(
    runs: Sequence[RunRecord] | RunSet,
    num_uavs: int = 20,
    num_tbs: int = 4,
    fig3c_cross_tier: Optional[bool] = None,
    default_cross_tier: bool = False,
) -> List[Claim]:
    """The verdicts (see the module docstring). ``fig3c_cross_tier``: Fig. 3c's regime (default:
    :data:`figures.FIG3C_CROSS_TIER` when the runs hold it, else whatever they hold)."""
    from .figures import FIG3C_CROSS_TIER

    runs = runs.complete if isinstance(runs, RunSet) else [r for r in runs if r.complete]
    d = _Data(runs)
    have_xt = {r.cross_tier for r in runs if r.num_uavs == num_uavs}
    xt_c = (
        fig3c_cross_tier
        if fig3c_cross_tier is not None
        else (FIG3C_CROSS_TIER if FIG3C_CROSS_TIER in have_xt else None)
    )
    xt_main = default_cross_tier if default_cross_tier in {r.cross_tier for r in runs} else None
    m, b = num_uavs, num_tbs
    others = [x for x in LEARNED if x != "hier_llm" and d.select(x, m, b, xt_main)]
    out: List[Claim] = []

    # Fig. 3a
    h_early, d_early = (d.curve_third(x, "transport_reward", m, b, xt_main, 0) for x in ("hier_llm", "ddqn"))
    h_late, d_late = (d.curve_third(x, "transport_reward", m, b, xt_main, 2) for x in ("hier_llm", "ddqn"))
    late = _verdict_higher(h_late, d_late)
    early = compare(h_early, d_early)
    v = late if late != REPRODUCED else (NOT_REPRODUCED if early == "above" else REPRODUCED)
    out.append(
        Claim(
            "3a",
            "hier_llm overtakes DDQN during training",
            v,
            f"first third: hier_llm {_fmt(h_early)} vs DDQN {_fmt(d_early)}; last third: hier_llm "
            f"{_fmt(h_late)} vs DDQN {_fmt(d_late)}" + ("; ahead from the start" if early == "above" else ""),
        )
    )
    h = d.final("hier_llm", "transport_reward", m, b, xt_main)
    parts = [(x, d.final(x, "transport_reward", m, b, xt_main)) for x in others]
    out.append(
        Claim(
            "3a",
            "hier_llm ends with the highest transport reward",
            _combine([_verdict_higher(h, s) for _, s in parts]) if parts else NO_DATA,
            f"hier_llm {_fmt(h)}; " + "; ".join(f"{x} {_fmt(s)}" for x, s in parts),
        )
    )

    # Fig. 3b
    hs = d.final("hier_llm", "survival_steps", m, b, xt_main)
    ds = d.final("ddqn", "survival_steps", m, b, xt_main)
    t_max = next((r.t_max_steps for r in d.select("hier_llm", m, b) if r.t_max_steps), None)
    out.append(
        Claim(
            "3b",
            "DDQN crashes earlier than hier_llm (shorter survival)",
            _verdict_higher(hs, ds),
            f"survival [steps]: hier_llm {_fmt(hs)}, DDQN {_fmt(ds)}",
        )
    )
    if t_max and hs[2]:
        bound = NEAR_T_MAX * t_max
        near = (math.nan, math.nan, 0)
        if hs[2] >= 2 and np.isfinite(hs[1]):
            near = (
                REPRODUCED
                if hs[0] - hs[1] >= bound
                else (NOT_REPRODUCED if hs[0] + hs[1] < bound else NOT_SEPARABLE)
            )
        else:
            near = NOT_SEPARABLE
        out.append(
            Claim(
                "3b",
                f"hier_llm survives near T_max (>= {NEAR_T_MAX:.0%} of T_max = {t_max} steps)",
                near,
                f"hier_llm {_fmt(hs)} against {bound:.0f} steps",
            )
        )
    else:
        out.append(Claim("3b", "hier_llm survives near T_max", NO_DATA, "no hier_llm run or no T_max"))

    # Fig. 3c
    fv = final_values(d.select("hier_llm", num_uavs=m, cross_tier=xt_c), "comm_reward")
    regime = {True: "shared carrier", False: "separate carriers", None: "regime as recorded"}[xt_c]
    if fv.empty or fv["num_tbs"].nunique() < 3 or 0 not in set(fv["num_tbs"]):
        out.append(
            Claim(
                "3c",
                f"comm reward dips at B = 1-2 and recovers ({regime})",
                NO_DATA,
                "needs hier_llm at B = 0, 1 or 2, and some B >= 3",
            )
        )
    else:
        by_b = {int(bb): mean_ci(g["value"].to_numpy()) for bb, g in fv.groupby("num_tbs")}
        dips = [bb for bb in (1, 2) if bb in by_b]
        after = [bb for bb in by_b if bb >= 3]
        if not dips or not after:
            out.append(
                Claim(
                    "3c",
                    f"comm reward dips at B = 1-2 and recovers ({regime})",
                    NO_DATA,
                    "needs hier_llm at B = 1 or 2 and at some B >= 3",
                )
            )
        else:
            dip = min(dips, key=lambda bb: by_b[bb][0])
            rec = max(after, key=lambda bb: by_b[bb][0])
            v = _combine([_verdict_higher(by_b[0], by_b[dip]), _verdict_higher(by_b[rec], by_b[dip])])
            out.append(
                Claim(
                    "3c",
                    f"hier_llm's comm reward dips at B = 1-2 and recovers ({regime})",
                    v,
                    f"B = 0: {_fmt(by_b[0])}; dip B = {dip}: {_fmt(by_b[dip])}; "
                    f"best B >= 3 (B = {rec}): {_fmt(by_b[rec])} Mbps",
                )
            )
    hc, _ = d.grid_per_seed("hier_llm", "comm_reward", "num_uavs", m, xt_c)
    parts = [
        (x, d.grid_per_seed(x, "comm_reward", "num_uavs", m, xt_c)[0]) for x in LEARNED if x != "hier_llm"
    ]
    parts = [(x, s) for x, s in parts if s[2]]
    out.append(
        Claim(
            "3c",
            f"hier_llm has the highest comm reward over the B grid ({regime})",
            _combine([_verdict_higher(hc, s) for _, s in parts]) if parts and hc[2] else NO_DATA,
            f"mean over B, per seed [Mbps]: hier_llm {_fmt(hc)}; "
            + "; ".join(f"{x} {_fmt(s)}" for x, s in parts),
        )
    )

    # Fig. 3d (lower is better: compare the other way round)
    hh, _ = d.grid_per_seed("hier_llm", "ho_prob", "num_tbs", b, xt_main)
    hsd, _ = d.grid_per_seed("hier_llm", "ho_prob", "num_tbs", b, xt_main, how="std")
    parts = [
        (
            x,
            d.grid_per_seed(x, "ho_prob", "num_tbs", b, xt_main)[0],
            d.grid_per_seed(x, "ho_prob", "num_tbs", b, xt_main, how="std")[0],
        )
        for x in LEARNED
        if x != "hier_llm"
    ]
    parts = [p for p in parts if p[1][2]]
    out.append(
        Claim(
            "3d",
            "hier_llm has the lowest HO probability over the M grid",
            _combine([_verdict_higher(s, hh) for _, s, _ in parts]) if parts and hh[2] else NO_DATA,
            f"mean over M, per seed [1/step]: hier_llm {_fmt(hh, 3)}; "
            + "; ".join(f"{x} {_fmt(s, 3)}" for x, s, _ in parts),
        )
    )
    out.append(
        Claim(
            "3d",
            "hier_llm's HO probability is the most stable over M (smallest std over the grid)",
            _combine([_verdict_higher(s, hsd) for _, _, s in parts]) if parts and hsd[2] else NO_DATA,
            f"std over M, per seed: hier_llm {_fmt(hsd, 3)}; "
            + "; ".join(f"{x} {_fmt(s, 3)}" for x, _, s in parts),
        )
    )

    # Ablations
    for abl in ("edge_only", "haps_only"):
        a = d.final(abl, "transport_reward", m, b, xt_main)
        out.append(
            Claim(
                "ablation",
                f"hier_llm above {abl} in transport reward (M = {m}, B = {b})",
                _verdict_higher(h, a),
                f"hier_llm {_fmt(h)}; {abl} {_fmt(a)}",
            )
        )
    return out


def ablation_table(
    runs: Sequence[RunRecord] | RunSet,
    num_uavs: int = 20,
    num_tbs: int = 4,
    cross_tier: Optional[bool] = None,
) -> str:
    """Markdown: the four paper metrics of hier_llm, edge_only, haps_only and DDQN at (M, B)."""
    runs = runs.complete if isinstance(runs, RunSet) else list(runs)
    d = _Data(runs)
    metrics = (
        ("transport_reward", "transport reward"),
        ("survival_steps", "survival [steps]"),
        ("comm_reward", "comm reward [Mbps]"),
        ("ho_prob", "HO prob. [1/step]"),
    )
    lines = ["| method | " + " | ".join(t for _, t in metrics) + " |", "|---|" + "---|" * len(metrics)]
    for x in ("hier_llm", "edge_only", "haps_only", "ddqn"):
        if not d.select(x, num_uavs, num_tbs, cross_tier):
            continue
        lines.append(
            f"| {method_label(x)} | "
            + " | ".join(_fmt(d.final(x, k, num_uavs, num_tbs, cross_tier), 4) for k, _ in metrics)
            + " |"
        )
    return "\n".join(lines) + "\n"


def _default_regime(runs) -> Optional[bool]:
    """The radio default (separate carriers) when the runs hold it, else None (any)."""
    runs = runs.complete if isinstance(runs, RunSet) else runs
    return False if any(r.cross_tier is False for r in runs) else None


def claims_table_markdown(claims: Sequence[Claim]) -> str:
    """The short table for the README: one row per claim, verdict in bold."""
    lines = ["| Fig. | paper claim | verdict | numbers (mean ± 95 % CI over seeds) |", "|---|---|---|---|"]
    for c in claims:
        lines.append(f"| {c.figure} | {c.claim} | **{c.verdict}** | {c.numbers} |")
    return "\n".join(lines) + "\n"


def readme_claims_table(results_dir) -> str:
    """The README's claims table for a results set (or run directories):
    ``from hetnet_uav.analysis.claims import readme_claims_table as t; print(t('results/quick'))``."""
    from .loading import load_runs

    return claims_table_markdown(paper_claims(load_runs(results_dir)))


def claims_markdown(
    runs: Sequence[RunRecord] | RunSet, header: str = "", num_uavs: int = 20, num_tbs: int = 4
) -> str:
    """``docs/figures/claims.md``: provenance, the verdicts with their numbers, the ablations."""
    claims = paper_claims(runs, num_uavs, num_tbs)
    counts: Dict[str, int] = {}
    for c in claims:
        counts[c.verdict] = counts.get(c.verdict, 0) + 1
    lines = [
        "# The paper's claims (Sec. V) against this results set",
        "",
        header,
        "Verdicts from 95 % Student-t intervals over seeds: *reproduced* (intervals separate in the "
        "claimed direction), *not reproduced* (they separate the other way), *not separable* (they "
        "overlap, or one seed only), *no data*. Generated by `hetnet_uav.analysis.claims`.",
        "",
        claims_table_markdown(claims),
        "Totals: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())) + ".",
        "",
        f"## Ablations at M = {num_uavs}, B = {num_tbs}",
        "",
        ablation_table(runs, num_uavs, num_tbs, _default_regime(runs)),
    ]
    return "\n".join(lines)


__all__ = [
    "Claim",
    "paper_claims",
    "claims_markdown",
    "claims_table_markdown",
    "readme_claims_table",
    "ablation_table",
    "compare",
    "is_reference",
]
