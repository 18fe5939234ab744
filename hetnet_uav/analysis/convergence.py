"""Is the budget converged? The slope of each learned method's learning curve over the last third.

For one run, the bins of its learning curve (:func:`hetnet_uav.analysis.results.learning_curve_bins`)
whose centre lies in the last third of training (progress > 2/3) are fitted by ordinary least
squares, ``mean_bin = a + s * progress``; the run's *last-third change* is ``s / 3``, the rise of
the fitted line across the last third, in the metric's unit. Across seeds: mean and 95 % t interval
(one seed: the OLS interval of that seed's slope, t with k - 2 degrees of freedom over its k bins).
A curve is *flat* when the interval contains 0, or when the change is within
:data:`FLAT_TOLERANCE` of the last third's level (a small drift that many seeds resolve).
"""

from __future__ import annotations

import math
from collections import defaultdict
from typing import Dict, List, Sequence, Tuple

import numpy as np
import pandas as pd

from .aggregate import is_reference, method_label, method_sort_key
from .loading import RunRecord
from .stats import mean_ci, t_quantile

#: A change across the last third below this fraction of its level counts as flat.
FLAT_TOLERANCE = 0.05
#: Metrics checked (the training curves of Fig. 3a and 3b).
CONVERGENCE_METRICS = ("transport_reward", "survival_steps")
#: At least this many non-empty bins in the last third to fit a slope.
MIN_BINS = 3


def run_bins(run: RunRecord) -> pd.DataFrame:
    """The run's learning-curve bins: stored ones (results set) or binned from episodes.csv."""
    if run.bins is not None and not run.bins.empty:
        return run.bins
    from .results import learning_curve_bins

    if run.budget_uav_steps is None or run.episodes.empty:
        return pd.DataFrame()
    return learning_curve_bins(run.episodes, run.budget_uav_steps / max(run.num_uavs, 1))


def last_third_change(bins: pd.DataFrame, metric: str) -> Tuple[float, float, float, int]:
    """``(change, ols_half_width, level, k)`` of one run: the fitted change across the last third,
    the 95 % half-width of that change from the OLS slope's standard error, the mean of the
    last-third bins, and their number k (NaNs when k < :data:`MIN_BINS`)."""
    col = f"{metric}_mean"
    if bins.empty or col not in bins.columns:
        return math.nan, math.nan, math.nan, 0
    sel = bins[(bins["progress"] > 2.0 / 3.0) & (bins["count"] > 0)]
    x = sel["progress"].to_numpy(dtype=float)
    y = sel[col].to_numpy(dtype=float)
    ok = np.isfinite(y)
    x, y = x[ok], y[ok]
    k = int(x.size)
    if k < MIN_BINS:
        return math.nan, math.nan, (float(y.mean()) if k else math.nan), k
    xm = x.mean()
    sxx = float(((x - xm) ** 2).sum())
    slope = float(((x - xm) * (y - y.mean())).sum() / sxx)
    resid = y - (y.mean() + slope * (x - xm))
    se = math.sqrt(float((resid**2).sum()) / (k - 2) / sxx) if k > 2 else math.nan
    half = t_quantile(0.975, k - 2) * se / 3.0 if k > 2 else math.nan
    return slope / 3.0, half, float(y.mean()), k


def convergence_table(
    runs: Sequence[RunRecord], metrics: Sequence[str] = CONVERGENCE_METRICS, tolerance: float = FLAT_TOLERANCE
) -> pd.DataFrame:
    """One row per learned method, setting (M, B, cross-tier) and metric.

    Columns: ``method, num_uavs, num_tbs, cross_tier, metric, n_seeds, level, change, ci95, flat,
    verdict`` (``change`` and ``ci95`` in the metric's unit, over the last third of training).
    """
    groups: Dict[Tuple, List[RunRecord]] = defaultdict(list)
    for r in runs:
        if not is_reference(r.method) and r.budget_uav_steps is not None:
            groups[(r.method, r.num_uavs, r.num_tbs, r.cross_tier)].append(r)
    rows = []
    for (method, m, b, xt), group in sorted(
        groups.items(), key=lambda kv: (method_sort_key(kv[0][0]), kv[0][1:3])
    ):
        for metric in metrics:
            fits = [last_third_change(run_bins(r), metric) for r in group]
            fits = [f for f in fits if np.isfinite(f[0])]
            key = {"method": method, "num_uavs": m, "num_tbs": b, "cross_tier": xt, "metric": metric}
            if not fits:
                rows.append({**key, "n_seeds": 0, "level": math.nan, "change": math.nan, "ci95": math.nan,
                             "flat": False,
                             "verdict": f"too few training episodes in the last third (< {MIN_BINS} bins)"})
                continue
            if len(fits) >= 2:
                change, half, n = mean_ci([f[0] for f in fits])
            else:
                change, half, n = fits[0][0], fits[0][1], 1
            level = float(np.mean([f[2] for f in fits]))
            in_ci = np.isfinite(half) and abs(change) <= half
            small = abs(change) <= tolerance * max(abs(level), 1e-12)
            flat = bool(in_ci or small)
            trend = "rising" if change > 0 else "falling"
            verdict = "flat" if flat else f"not flat: still {trend}"
            rows.append({**key, "n_seeds": n, "level": level, "change": change, "ci95": half, "flat": flat,
                         "verdict": verdict})
    return pd.DataFrame(
        rows,
        columns=[
            "method",
            "num_uavs",
            "num_tbs",
            "cross_tier",
            "metric",
            "n_seeds",
            "level",
            "change",
            "ci95",
            "flat",
            "verdict",
        ],
    )


def convergence_markdown(table: pd.DataFrame) -> str:
    """The table as a Markdown section (``## Converged budget``)."""
    lines = [
        "## Converged budget (learning curve over the last third of training)",
        "",
        "Change of the OLS line through the last-third bins of each run's learning curve, across the "
        f"last third (mean over seeds ± 95 % t half-width; one seed: the OLS interval). Flat: the interval "
        f"contains 0 or the change is within {100 * FLAT_TOLERANCE:.0f} % of the level.",
        "",
        "| method | M | B | cross-tier | metric | seeds | level | change over last third | verdict |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for _, r in table.iterrows():
        ch = (
            "–"
            if not np.isfinite(r["change"])
            else (
                f"{r['change']:+.3g} ± {r['ci95']:.2g}" if np.isfinite(r["ci95"]) else f"{r['change']:+.3g}"
            )
        )
        level = f"{r['level']:.4g}" if np.isfinite(r["level"]) else "–"
        xt = (
            "–"
            if r["cross_tier"] is None or (isinstance(r["cross_tier"], float) and math.isnan(r["cross_tier"]))
            else ("on" if r["cross_tier"] else "off")
        )
        flag = r["verdict"] if r["flat"] else f"**{r['verdict']}**"
        lines.append(
            f"| {method_label(r['method'])} | {r['num_uavs']} | {r['num_tbs']} | {xt} | {r['metric']} | "
            f"{int(r['n_seeds'])} | {level} | {ch} | {flag} |"
        )
    not_flat = table[~table["flat"].astype(bool)] if len(table) else table
    lines += ["", f"{len(not_flat)} of {len(table)} curves not flat." if len(table) else "No learned run."]
    return "\n".join(lines) + "\n"
