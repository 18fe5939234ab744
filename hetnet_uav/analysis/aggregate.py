"""Aggregation over seeds: training curves and final (evaluation) metrics per method and setting.

Formulas (docs/modeling/analysis.md):
- training curve of one run: the metric of its UAV-episodes in order of ending
  (``episode`` column of episodes.csv), smoothed by a trailing moving average of
  ``window`` UAV-episodes;
- across seeds at UAV-episode index k (runs truncated to the shortest one): mean and the
  half-width of the 95 % Student-t confidence interval, t_{0.975, n-1} s / sqrt(n);
- final value of one run: the mean of the metric over the rows of its eval.csv (all
  evaluation seeds and UAV-episodes); across seeds the same mean and t interval.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

import numpy as np
import pandas as pd

from .loading import RunRecord
from .stats import mean_ci, mean_ci_columns, moving_average

#: Reference policies (no learning; evaluated only, eval.csv without training episodes):
#: the one place that says which method names are references. Figures draw them muted
#: (grey, dashed/dotted, thin; horizontal lines on the training curves), tables mark them.
#: ``scripted_naive`` is ``scripted`` with ``method.avoid_neighbours=false``.
REFERENCE_METHODS = ("random", "hover_best_node", "scripted", "scripted_naive")

#: Paper order and display names of the methods (others are appended in name order; the
#: references come last).
METHOD_ORDER = ("hier_llm", "ddqn", "envelope", "edge_only", "haps_only") + REFERENCE_METHODS
METHOD_LABELS = {
    "hier_llm": "Hierarchical LLM (proposed)",
    "ddqn": "DDQN",
    "envelope": "Envelope MORL",
    "edge_only": "Edge-LLM only (ablation)",
    "haps_only": "HAPS-LLM only (ablation)",
    "random": "random (reference)",
    "hover_best_node": "hover, best node (reference)",
    "scripted": "scripted (reference)",
    "scripted_naive": "scripted, no avoidance (reference)",
}


def is_reference(method: str) -> bool:
    """A reference policy (:data:`REFERENCE_METHODS`), not a learned method."""
    return str(method) in REFERENCE_METHODS

#: Final metrics of the summary table: column of eval.csv -> (display name, unit).
SUMMARY_METRICS = {
    "transport_reward": ("transport reward", "-"),
    "survival_steps": ("survival", "steps"),
    "comm_reward": ("communication reward", "Mbps"),
    "ho_prob": ("HO probability", "1/step"),
    "collision": ("collision rate", "-"),
    "reached_target": ("target reached", "-"),
    "mean_rate_mbps": ("mean rate", "Mbps"),
    "over_quota_frac": ("steps on an over-quota node", "-"),
}


def method_sort_key(method: str) -> Tuple[int, int, str]:
    """Paper order; unknown learned methods after the known ones, the references last."""
    if is_reference(method):
        return (2, REFERENCE_METHODS.index(method), method)
    if method in METHOD_ORDER:
        return (0, METHOD_ORDER.index(method), method)
    return (1, 0, method)


def method_label(method: str) -> str:
    return METHOD_LABELS.get(method, method)


def auto_window(lengths: Iterable[int], fraction: float = 0.10, maximum: int = 200) -> int:
    """Default smoothing window: 10 % of the shortest curve, between 1 and ``maximum`` episodes."""
    lengths = [int(n) for n in lengths if int(n) > 0]
    if not lengths:
        return 1
    return int(max(1, min(maximum, round(fraction * min(lengths)))))


def training_curves(runs: Sequence[RunRecord], metric: str, window: Optional[int] = None) -> pd.DataFrame:
    """Smoothed training curve per method, mean and 95 % CI over seeds.

    Args:
        runs: complete runs of one scenario setting (their ``episodes`` tables are used).
        metric: a column of episodes.csv, e.g. ``transport_reward`` or ``survival_steps``.
        window: moving-average window [UAV-episodes]; None = :func:`auto_window`.

    Returns:
        Columns ``method, episode, mean, ci95, n_seeds, window`` (``ci95`` = half-width,
        NaN with one seed); one row per method and UAV-episode index 0 … L-1, L the
        shortest run of that method.
    """
    per_method: Dict[str, List[np.ndarray]] = defaultdict(list)
    for r in runs:
        if is_reference(r.method) or r.episodes.empty or metric not in r.episodes.columns:
            continue  # references are drawn as lines at their evaluation mean (figures.py)
        per_method[r.method].append(r.episodes[metric].to_numpy(dtype=float))
    if window is None:
        window = auto_window(len(y) for ys in per_method.values() for y in ys)
    if int(window) < 1:
        raise ValueError(f"smoothing_window={window} must be >= 1 (UAV-episodes)")
    frames = []
    for method in sorted(per_method, key=method_sort_key):
        series = per_method[method]
        length = min(len(y) for y in series)
        if length == 0:
            continue
        stack = np.stack([moving_average(y[:length], window) for y in series])
        mean, half, n = mean_ci_columns(stack)
        frames.append(pd.DataFrame({"method": method, "episode": np.arange(length), "mean": mean,
                                    "ci95": half, "n_seeds": n, "window": int(window)}))
    if not frames:
        return pd.DataFrame(columns=["method", "episode", "mean", "ci95", "n_seeds", "window"])
    return pd.concat(frames, ignore_index=True)


def final_values(runs: Sequence[RunRecord], metric: str) -> pd.DataFrame:
    """One row per run: ``method, num_uavs, num_tbs, seed, value`` = mean of ``metric`` in eval.csv."""
    rows = []
    for r in runs:
        if r.eval.empty or metric not in r.eval.columns:
            continue
        values = pd.to_numeric(r.eval[metric], errors="coerce").to_numpy(dtype=float)
        values = values[np.isfinite(values)]
        if values.size:
            rows.append({"method": r.method, "num_uavs": r.num_uavs, "num_tbs": r.num_tbs, "seed": r.seed,
                         "value": float(values.mean()), "run": r.name})
    return pd.DataFrame(rows, columns=["method", "num_uavs", "num_tbs", "seed", "value", "run"])


def aggregate_final(values: pd.DataFrame, by: Sequence[str] = ("method", "num_uavs", "num_tbs")) -> pd.DataFrame:
    """Mean and 95 % CI over seeds of :func:`final_values`, per ``by`` group.

    Returns columns ``*by, mean, ci95, n_seeds``, methods in paper order.
    """
    by = list(by)
    rows = []
    if not values.empty:
        for key, group in values.groupby(by, sort=True):
            key = key if isinstance(key, tuple) else (key,)
            mean, half, n = mean_ci(group["value"].to_numpy())
            rows.append({**dict(zip(by, key)), "mean": mean, "ci95": half, "n_seeds": n})
    out = pd.DataFrame(rows, columns=[*by, "mean", "ci95", "n_seeds"])
    if "method" in by and not out.empty:
        out["_order"] = out["method"].map(lambda m: method_sort_key(m))
        out = out.sort_values(["_order", *[b for b in by if b != "method"]]).drop(columns="_order")
    return out.reset_index(drop=True)


def summary_table(runs: Sequence[RunRecord], failed: Sequence[RunRecord] = ()) -> pd.DataFrame:
    """Final metrics per method and setting: ``<metric>_mean``, ``<metric>_ci95`` and counts.

    Columns: ``method, num_uavs, num_tbs, reference, n_seeds, n_failed`` (``reference``: a
    policy of :data:`REFERENCE_METHODS`), then for every metric of
    :data:`SUMMARY_METRICS` present in eval.csv its mean and CI half-width over seeds.
    """
    keys = ["method", "num_uavs", "num_tbs"]
    settings = sorted({r.setting for r in [*runs, *failed]}, key=lambda s: (method_sort_key(s[0]), s[1], s[2]))
    table = pd.DataFrame(settings, columns=keys)
    if table.empty:
        return pd.DataFrame(columns=keys + ["reference", "n_seeds", "n_failed"])
    seeds = defaultdict(set)
    for r in runs:
        seeds[r.setting].add(r.seed)
    n_failed = defaultdict(int)
    for r in failed:
        n_failed[r.setting] += 1
    table["reference"] = [is_reference(s[0]) for s in settings]
    budget = defaultdict(set)
    for r in runs:
        if getattr(r, "budget_uav_steps", None) is not None:
            budget[r.setting].add(int(r.budget_uav_steps))
    # training budget in UAV transitions (references: 0, they do not train); several: the smallest
    table["budget_uav_steps"] = [min(budget[tuple(s)]) if budget[tuple(s)] else 0 for s in settings]
    table["n_seeds"] = [len(seeds[tuple(s)]) for s in settings]
    table["n_failed"] = [n_failed[tuple(s)] for s in settings]
    for metric in SUMMARY_METRICS:
        agg = aggregate_final(final_values(runs, metric))
        if agg.empty:
            continue
        agg = agg.rename(columns={"mean": f"{metric}_mean", "ci95": f"{metric}_ci95"}).drop(columns="n_seeds")
        table = table.merge(agg, on=keys, how="left")
    return table


def summary_markdown(table: pd.DataFrame, problems: Sequence[str] = (), not_drawn: Sequence[str] = (),
                     notes: Sequence[str] = ()) -> str:
    """The summary table as Markdown (``mean ± 95 % CI half-width``; reference policies marked),
    then the missing / failed jobs, the figures not drawn and why, and notes on the figures."""
    metrics = [m for m in SUMMARY_METRICS if f"{m}_mean" in table.columns]
    regime = "cross_tier" in table.columns
    header = ["method", "M", "B", *(["cross-tier"] if regime else []), "seeds",
              "budget [UAV transitions]"] + [
        f"{SUMMARY_METRICS[m][0]} [{SUMMARY_METRICS[m][1]}]" for m in metrics]
    lines = ["# Final metrics (evaluation, greedy policy)", "",
             "Mean over seeds ± half-width of the 95 % Student-t confidence interval "
             "(no interval with one seed). Each seed's value is the mean over its eval.csv rows.", "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]

    def cell(mean: float, half: float) -> str:
        if not np.isfinite(mean):
            return "–"
        return f"{mean:.4g} ± {half:.2g}" if np.isfinite(half) else f"{mean:.4g}"

    for _, row in table.iterrows():
        seeds = f"{int(row['n_seeds'])}" + (f" ({int(row['n_failed'])} failed)" if row.get("n_failed", 0) else "")
        name = method_label(row["method"])
        if is_reference(row["method"]) and "(reference)" not in name:
            name += " (reference)"
        b = int(row.get("budget_uav_steps", 0) or 0)
        cells = [name, str(row["num_uavs"]), str(row["num_tbs"])]
        cells += [str(row["cross_tier"])] if regime else []
        cells += [seeds, f"{b:,}" if b else "– (no training)"]
        cells += [cell(row[f"{m}_mean"], row[f"{m}_ci95"]) for m in metrics]
        lines.append("| " + " | ".join(cells) + " |")
    if any(is_reference(m) for m in table.get("method", [])):
        lines += ["", "Rows marked (reference) are policies without learning (" + ", ".join(REFERENCE_METHODS)
                  + "), evaluated like the learned methods."]
    if problems:
        lines += ["", "## Missing or failed jobs (not in the table)", ""] + [f"- {p}" for p in problems]
    if not_drawn:
        lines += ["", "## Figures not drawn", ""] + [f"- {p}" for p in not_drawn]
    if notes:
        lines += ["", "## Notes on the figures", ""] + [f"- {p}" for p in notes]
    return "\n".join(lines) + "\n"


def binned_training_curves(runs: Sequence[RunRecord], metric: str) -> pd.DataFrame:
    """Training curve per method from results-set bins (:attr:`RunRecord.bins`): per bin of
    training progress the mean over seeds of each seed's bin mean, with the 95 % t interval.

    Returns the columns of :func:`training_curves`; ``episode`` holds the bin centre in UAV
    transitions (progress x the method's budget) and ``window`` the bin width in UAV transitions.
    """
    col = f"{metric}_mean"
    per_method: Dict[str, List[RunRecord]] = defaultdict(list)
    for r in runs:
        if is_reference(r.method) or r.bins is None or r.bins.empty or col not in r.bins.columns:
            continue
        per_method[r.method].append(r)
    frames = []
    for method in sorted(per_method, key=method_sort_key):
        group = per_method[method]
        n_bins = min(len(r.bins) for r in group)
        stack = np.stack([r.bins[col].to_numpy(dtype=float)[:n_bins] for r in group])
        if not np.isfinite(stack).any():
            continue
        mean, half, n = mean_ci_columns(stack)
        budget = float(min(r.budget_uav_steps or 0 for r in group))
        progress = group[0].bins["progress"].to_numpy(dtype=float)[:n_bins]
        width = int(round(budget / max(n_bins, 1)))
        frames.append(pd.DataFrame({"method": method, "episode": progress * budget, "mean": mean,
                                    "ci95": half, "n_seeds": n, "window": width}))
    if not frames:
        return pd.DataFrame(columns=["method", "episode", "mean", "ci95", "n_seeds", "window"])
    out = pd.concat(frames, ignore_index=True)
    return out[np.isfinite(out["mean"].to_numpy(dtype=float))].reset_index(drop=True)
