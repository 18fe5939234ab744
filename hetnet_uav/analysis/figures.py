"""The paper's Fig. 3a-d and summary tables from run / multirun directories.

``make_figures(dirs, out_dir)`` writes, as PNG and PDF:

- ``fig3a_transport_reward``: training curve of Σ_t R_tran,t per UAV-episode (M = 20, B = 4);
- ``fig3b_survival``: training curve of the episode length in control steps (M = 20, B = 4);
- ``fig3c_comm_reward_vs_tbs``: evaluation communication reward (mean WR, Mbps) vs B;
- ``fig3d_ho_prob_vs_uavs``: evaluation handover probability vs M;

each per method, mean over seeds with a 95 % confidence band ("one seed, no interval" when
n = 1), plus ``summary.csv`` / ``summary.md`` (final metrics per method and setting) and
``problems.txt`` listing missing or failed jobs (which are left out, never silently).
Reference policies (:data:`aggregate.REFERENCE_METHODS`) are drawn muted: grey dashed /
dotted horizontal lines at their evaluation mean on Fig. 3a/3b, thin grey lines on 3c/3d.
Bounded quantities (survival, comm reward, HO probability) have y-axes from 0. Settings a
figure leaves out (other M on 3c, other B on 3d, x values a method lacks) are named in a
note under the figure and in ``summary.md``. Drawing uses matplotlib's object API
(no pyplot state), so it is safe in worker processes and tests.
"""

from __future__ import annotations

import logging
import os
from collections import Counter
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from .aggregate import (REFERENCE_METHODS, aggregate_final, binned_training_curves, final_values,
                        is_reference, method_label, method_sort_key, summary_markdown, summary_table,
                        training_curves)
from .loading import AnalysisInputError, RunRecord, RunSet, load_runs
from .regimes import check_not_mixed, provenance_header, provenance_lines, regime_label

log = logging.getLogger(__name__)

FIGURE_NAMES = ("fig3a_transport_reward", "fig3b_survival", "fig3c_comm_reward_vs_tbs", "fig3d_ho_prob_vs_uavs")
#: Fig. 3c of the other radio regime, drawn when the runs hold both (docs/modeling/radio.md).
FIG3C_OTHER = "fig3c_comm_reward_vs_tbs_separate_carriers"

#: The radio regime of the paper's Fig. 3c (``radio.cross_tier_interference``): the paper explains
#: its dip at B = 1-2 by TBS-HAPS interference, i.e. tiers that share the carrier.
FIG3C_CROSS_TIER = True
#: The regime of Fig. 3a, 3b and 3d: the radio model's default (separate carriers, Table I's
#: 2.0 / 2.1 GHz); used when the runs at a setting hold both regimes.
DEFAULT_CROSS_TIER = False


def _in_regime(runs: Sequence[RunRecord], cross_tier: Optional[bool]) -> List[RunRecord]:
    """Runs of that regime; runs whose config does not say (old run directories) count as any."""
    return [r for r in runs if r.cross_tier is None or r.cross_tier == cross_tier]


def _prefer_regime(runs: Sequence[RunRecord], preferred: bool) -> List[RunRecord]:
    """The runs of ``preferred`` when there are any, else all of them (one regime, or unrecorded)."""
    chosen = [r for r in runs if r.cross_tier == preferred]
    return chosen if chosen and len(chosen) < len(runs) else list(runs)

METHOD_STYLE = {
    "hier_llm": {"color": "tab:red", "marker": "o"},
    "ddqn": {"color": "tab:blue", "marker": "s"},
    "envelope": {"color": "tab:green", "marker": "^"},
    "edge_only": {"color": "tab:orange", "marker": "v"},
    "haps_only": {"color": "tab:purple", "marker": "D"},
}


#: Muted styles of the reference policies (grey shades, dashed / dotted, thin).
REFERENCE_STYLE = {
    "random": {"color": "0.35", "ls": ":", "marker": "x"},
    "hover_best_node": {"color": "0.55", "ls": "--", "marker": "+"},
    "scripted": {"color": "0.25", "ls": "-.", "marker": "1"},
    "scripted_naive": {"color": "0.65", "ls": (0, (5, 2, 1, 2, 1, 2)), "marker": "2"},
}
REFERENCE_LW = 1.0


def _style(method: str) -> dict:
    if is_reference(method):
        return REFERENCE_STYLE.get(method, {"color": "0.5", "ls": "--", "marker": "x"})
    return METHOD_STYLE.get(method, {"color": "tab:brown", "marker": "x"})


def interval_note(n_seeds: Sequence[int], what: str = "band") -> str:
    """The subtitle's words on the interval: it is drawn only where n >= 2."""
    n = [int(v) for v in n_seeds]
    if not n or max(n) <= 1:
        return "one seed, no interval"
    if min(n) <= 1:
        return f"{what}: 95 % CI over seeds (none where n = 1: one seed, no interval)"
    return f"{what}: 95 % CI over seeds"


def _n_label(ns: Sequence[int]) -> str:
    lo, hi = int(min(ns)), int(max(ns))
    return f"n={hi}" if lo == hi else f"n={lo}–{hi}"


def _footnote(fig: Figure, notes: Sequence[str]) -> None:
    """Notes under the axes; the constrained layout keeps a strip free for them."""
    if notes:
        strip = min(0.3, 0.012 + 0.032 * len(notes))
        fig.set_layout_engine("constrained", rect=(0.0, strip, 1.0, 1.0 - strip))
        fig.text(0.01, 0.008, "\n".join(notes), fontsize=6.5, color="0.3", ha="left", va="bottom", gid="notes")


# --------------------------------------------------------------------------- setting choice
def _pick_setting(runs: Sequence[RunRecord], num_uavs: int, num_tbs: int) -> Optional[Tuple[int, int]]:
    """(M, B) of the training curves: the reference setting if present, else the most common."""
    settings = Counter((r.num_uavs, r.num_tbs) for r in runs)
    if not settings:
        return None
    if (num_uavs, num_tbs) in settings:
        return num_uavs, num_tbs
    return max(settings, key=lambda s: (settings[s], -abs(s[0] - num_uavs) - abs(s[1] - num_tbs)))


def _pick_value(values: Sequence[int], preferred: int) -> Optional[int]:
    counts = Counter(values)
    if not counts:
        return None
    if preferred in counts:
        return preferred
    return max(counts, key=lambda v: (counts[v], -abs(v - preferred)))


# --------------------------------------------------------------------------- drawing
def _new_figure() -> Tuple[Figure, "object"]:
    fig = Figure(figsize=(6.4, 4.4), layout="constrained")
    return fig, fig.add_subplot(1, 1, 1)


def plot_training_curves(curves: pd.DataFrame, ylabel: str, title: str, references: Optional[pd.DataFrame] = None,
                         y_from_zero: bool = False, notes: Sequence[str] = (), y_max: Optional[float] = None,
                         binned: bool = False) -> Figure:
    """One line per method (``gid`` = method) and its CI band (``gid`` = method + ``_ci``);
    reference policies as muted horizontal lines at their evaluation mean (``gid`` = method).

    Args:
        curves: output of :func:`hetnet_uav.analysis.aggregate.training_curves`.
        references: :func:`aggregate_final` rows (``method, mean, ci95, n_seeds``) of the
            reference policies, or None.
        y_from_zero: a bounded quantity (survival): the y-axis starts at 0.
        y_max: the quantity's upper bound (survival: T_max in steps); CI bands are clipped to
            [0, y_max] and the axis ends just above it (a 2-seed t-band reaches far past T_max).
        binned: ``curves`` come from :func:`aggregate.binned_training_curves` (x in UAV
            transitions, one point per bin of training) rather than a moving average.
    """
    fig, ax = _new_figure()
    n_seeds = []
    for method in sorted(curves["method"].unique(), key=method_sort_key):
        c = curves[curves["method"] == method]
        x, mean, half = c["episode"].to_numpy(), c["mean"].to_numpy(), c["ci95"].to_numpy()
        st = _style(method)
        ax.plot(x, mean, color=st["color"], lw=1.5, label=f"{method_label(method)} (n={int(c['n_seeds'].max())})",
                gid=method)
        if np.isfinite(half).any():
            lo, hi = mean - half, mean + half
            if y_max is not None:
                lo, hi = np.clip(lo, 0.0, y_max), np.clip(hi, 0.0, y_max)
            ax.fill_between(x, lo, hi, color=st["color"], alpha=0.2, lw=0, gid=f"{method}_ci")
        n_seeds.append(int(c["n_seeds"].max()))
    if references is not None and not references.empty:
        for method in sorted(references["method"].unique(), key=method_sort_key):
            r = references[references["method"] == method]
            st = _style(method)
            ax.axhline(float(r["mean"].mean()), color=st["color"], ls=st["ls"], lw=REFERENCE_LW, gid=method,
                       label=f"{method_label(method)}: eval mean ({_n_label(r['n_seeds'])})")
    window = int(curves["window"].iloc[0]) if len(curves) else 1
    ax.set_ylabel(ylabel)
    if binned:
        ax.set_xlabel("training progress [UAV transitions]")
        ax.set_title(f"{title}\nmean of the UAV-episodes ending in each bin of {window:,} UAV transitions; "
                     f"{interval_note(n_seeds)}", fontsize=9)
    else:
        ax.set_xlabel("UAV-episode (index in order of ending)")
        ax.set_title(f"{title}\nmoving average over {window} UAV-episodes; {interval_note(n_seeds)}",
                     fontsize=9)
    if y_from_zero:
        top = max(ax.get_ylim()[1], 1e-12) if y_max is None else 1.05 * y_max
        ax.set_ylim(bottom=0.0, top=top)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    _footnote(fig, notes)
    return fig


#: ``x_scale="auto"`` draws a log axis when the swept values span more than this factor
#: (the paper's M = 5 … 30 spans 6: linear; M = 30 … 1000 spans 33: log)
LOG_AXIS_SPAN = 10.0
X_SCALES = ("auto", "linear", "log")


def _axis_scale(values: Sequence[float], scale: str, span: float, name: str) -> str:
    """``linear`` or ``log`` for an axis through the finite ``values``: ``scale`` itself, or
    for ``auto`` log when every value is > 0 and max / min > ``span``. ``name``: the argument
    named in the errors."""
    if scale not in X_SCALES:
        raise ValueError(f"{name}={scale!r}; allowed: {', '.join(X_SCALES)}")
    vals = [float(v) for v in values if np.isfinite(v)]
    if scale == "log" and vals and min(vals) <= 0:
        raise ValueError(f"{name}='log' needs positive values, got {min(vals):g}")
    if scale != "auto":
        return scale
    return "log" if vals and min(vals) > 0 and max(vals) / min(vals) > span else "linear"


def sweep_x_scale(values: Sequence[float], x_scale: str = "auto") -> str:
    """``linear`` or ``log`` for an axis through ``values``: ``auto`` is log when every value
    is > 0 and max / min > :data:`LOG_AXIS_SPAN` (more than a decade), so that M = 30 does not
    sit on top of M = 100 beside M = 1000; an axis through 0 (B = 0 TBSs) stays linear."""
    return _axis_scale(values, x_scale, LOG_AXIS_SPAN, "x_scale")


#: ``y_scale="auto"`` draws a log y-axis when the plotted means span more than this factor:
#: a handover probability of 0.8 (the random reference) beside 0.001-0.01 (every other policy)
#: flattens the others onto the axis on a linear scale
LOG_Y_SPAN = 100.0


def sweep_y_scale(means: Sequence[float], y_scale: str = "auto") -> str:
    """``linear`` or ``log`` for a y-axis through ``means``: ``auto`` is log when every finite
    mean is > 0 and max / min > :data:`LOG_Y_SPAN` (two decades)."""
    return _axis_scale(means, y_scale, LOG_Y_SPAN, "y_scale")


def plot_sweep(agg: pd.DataFrame, x: str, xlabel: str, ylabel: str, title: str, y_from_zero: bool = False,
               notes: Sequence[str] = (), x_scale: str = "auto", y_scale: str = "linear") -> Figure:
    """Mean vs ``x`` per method (``gid`` = method) with CI band (``gid`` = method + ``_ci``);
    reference policies thin, grey and dashed, without bands.

    Args:
        agg: output of :func:`hetnet_uav.analysis.aggregate.aggregate_final` grouped by
            ``method`` and ``x``.
        y_from_zero: a bounded quantity (probability, rate): the y-axis starts at 0.
        notes: lines written under the axes (left-out settings).
        x_scale: ``auto`` (:func:`sweep_x_scale`), ``linear`` or ``log``; a log axis keeps
            one plain-number tick per swept value.
        y_scale: ``linear``, ``log`` or ``auto`` (:func:`sweep_y_scale`); on a log axis the
            interval bands are clipped at the axis' bottom and ``y_from_zero`` does not apply.
    """
    y_log = sweep_y_scale(agg["mean"].to_numpy() if len(agg) else [], y_scale) == "log"
    fig, ax = _new_figure()
    learned_n = []
    for method in sorted(agg["method"].unique(), key=method_sort_key):
        a = agg[agg["method"] == method].sort_values(x)
        xs, mean, half = a[x].to_numpy(), a["mean"].to_numpy(), a["ci95"].to_numpy()
        st = _style(method)
        label = f"{method_label(method)} ({_n_label(a['n_seeds'])})"
        if is_reference(method):
            ax.plot(xs, mean, color=st["color"], ls=st["ls"], marker=st["marker"], ms=5, lw=REFERENCE_LW,
                    gid=method, label=label)
            continue
        learned_n += [int(v) for v in a["n_seeds"]]
        ax.plot(xs, mean, color=st["color"], marker=st["marker"], lw=1.5, gid=method, label=label)
        if np.isfinite(half).any():
            if len(xs) > 1:
                ax.fill_between(xs, mean - half, mean + half, color=st["color"], alpha=0.2, lw=0, gid=f"{method}_ci")
            else:  # one point: an error bar
                ax.errorbar(xs, mean, yerr=half, color=st["color"], capsize=4, lw=1, gid=f"{method}_ci")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    n_for_note = learned_n or [int(v) for v in agg["n_seeds"]]
    ax.set_title(f"{title}\nevaluation (greedy policy); {interval_note(n_for_note)}", fontsize=9)
    values = sorted(agg[x].unique())
    if sweep_x_scale(values, x_scale) == "log":
        from matplotlib.ticker import NullFormatter, NullLocator, ScalarFormatter

        ax.set_xscale("log")
        ax.xaxis.set_minor_locator(NullLocator())  # only the swept values, as on the linear axis
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.xaxis.set_major_formatter(ScalarFormatter())
        ax.set_xlabel(f"{xlabel} (log scale)")
    if values:
        ax.set_xticks(values)
    if y_log:
        ax.set_yscale("log", nonpositive="clip")
        ax.set_ylabel(f"{ylabel}\n(log scale)")
    elif y_from_zero:  # from 0, unless a mean lies below it (WR counts the handover penalty: it can be < 0)
        top = max(ax.get_ylim()[1], 1e-12)
        low = float(np.nanmin(agg["mean"].to_numpy())) if len(agg) else 0.0
        ax.set_ylim(bottom=min(0.0, low - 0.05 * (top - low)) if low < 0 else 0.0, top=top)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    _footnote(fig, notes)
    return fig


def _fmt_values(values: Sequence[int]) -> str:
    return ", ".join(str(v) for v in sorted(set(int(x) for x in values)))


def _t_max_steps(runs: Sequence[RunRecord]) -> Optional[float]:
    """T_max in control steps of ``runs`` (the bound of survival), None when no config says it."""
    values = [r.t_max_steps for r in runs if getattr(r, "t_max_steps", None)]
    return float(max(values)) if values else None


def budget_note(runs: Sequence[RunRecord]) -> str:
    """The training budget behind the learned methods of ``runs``, e.g.
    ``training budget: 3,000,000 UAV transitions per run (train=paper)``."""
    budgets = sorted({(r.budget_uav_steps, r.profile) for r in runs if r.budget_uav_steps is not None})
    if not budgets:
        return "no learned method (reference policies only)"
    parts = [f"{b:,} ({p})" if p else f"{b:,}" for b, p in budgets]
    return "training budget: " + " / ".join(parts) + " UAV transitions per run; references do not train"


def short_budget_note(runs: Sequence[RunRecord]) -> Optional[str]:
    """Where a learned run's budget is shorter than one flight: ``budget / M`` vector steps
    below T_max (each of the M UAVs gains that many steps of experience), e.g. at M = 1000
    with 10^6 transitions, 1,000 steps against a 1,200-step flight. None when no run is."""
    short = sorted({(r.num_uavs, r.budget_uav_steps // max(r.num_uavs, 1), r.t_max_steps) for r in runs
                    if r.budget_uav_steps is not None and r.t_max_steps
                    and r.budget_uav_steps // max(r.num_uavs, 1) < r.t_max_steps})
    if not short:
        return None
    parts = [f"M = {m} ({steps:,} steps per UAV)" for m, steps, _ in short]
    t_max = _fmt_values([t for _, _, t in short])
    return f"budget shorter than one flight of T_max = {t_max} steps at " + ", ".join(parts)


def _sweep_notes(runs: Sequence[RunRecord], fixed: str, fixed_value: int, x: str, fixed_sym: str, x_sym: str,
                 agg: pd.DataFrame) -> List[str]:
    """Name what a sweep figure leaves out: runs at another M (3c) / B (3d), and x values a
    method lacks while others have them."""
    notes = []
    short = short_budget_note([r for r in runs if getattr(r, fixed) == fixed_value])
    if short:
        notes.append(short)
    other = [r for r in runs if getattr(r, fixed) != fixed_value]
    if other:
        notes.append(f"drawn at {fixed_sym} = {fixed_value}; left out {len(other)} runs at {fixed_sym} = "
                     f"{_fmt_values([getattr(r, fixed) for r in other])}")
    if not agg.empty:
        all_x = set(int(v) for v in agg[x])
        for method in sorted(agg["method"].unique(), key=method_sort_key):
            have = set(int(v) for v in agg[agg["method"] == method][x])
            lacking = sorted(all_x - have)
            if lacking:
                notes.append(f"{method_label(method)}: no complete run at {x_sym} = {_fmt_values(lacking)}")
    return notes


def draw_figures(runset: RunSet, smoothing_window: Optional[int] = None, reference_uavs: int = 20,
                 reference_tbs: int = 4, notes: Optional[Dict[str, List[str]]] = None, m_scale: str = "auto",
                 ho_scale: str = "auto",
                 set_info: Optional[dict] = None) -> Tuple[Dict[str, Figure], Dict[str, str]]:
    """Draw Fig. 3a-d from the complete runs of ``runset``.

    Args:
        smoothing_window: moving-average window of the training curves [UAV-episodes];
            None = 10 % of the shortest curve (see :func:`aggregate.auto_window`).
        reference_uavs, reference_tbs: the setting of the training curves (paper: M = 20,
            B = 4), the M of Fig. 3c and the B of Fig. 3d; when absent from the data, the
            most common value is used and named in the title.

        notes: if given, filled with name -> the lines a figure writes under its axes (the
            settings it leaves out).
        m_scale: the M axis of Fig. 3d, ``auto`` (log beyond a decade: ``conf/exp/fig3d_large``),
            ``linear`` or ``log``.
        ho_scale: the handover-probability axis of Fig. 3d, ``auto`` (log when the means span
            more than two decades, e.g. with the random reference's 0.8), ``linear`` or ``log``.
        set_info: ``results_set.json`` of a results set (its command goes into the footers).

    Each figure draws one regime (:mod:`hetnet_uav.analysis.regimes`); runs that differ in
    anything but the swept key and the seed raise :class:`regimes.MixedRunsError`. Fig. 3c is
    drawn for :data:`FIG3C_CROSS_TIER` and, when the runs hold the other regime too, again as
    :data:`FIG3C_OTHER`.

    Returns:
        ``(figures, skipped)``: name -> Figure for the figures with data, and name -> reason
        for those without.
    """
    runs = runset.complete
    figures: Dict[str, Figure] = {}
    skipped: Dict[str, str] = {}
    notes = notes if notes is not None else {}
    set_info = set_info or {}
    setting = _pick_setting(runs, reference_uavs, reference_tbs)
    if setting is None:
        return figures, {name: "no complete run" for name in FIGURE_NAMES}
    m, b = setting
    curve_runs = _prefer_regime([r for r in runs if (r.num_uavs, r.num_tbs) == setting], DEFAULT_CROSS_TIER)
    learned = [r for r in curve_runs if not is_reference(r.method)]
    refs = [r for r in curve_runs if is_reference(r.method)]
    dt_s = next((r.dt_s for r in curve_runs if np.isfinite(r.dt_s)), None)
    step = f"{dt_s:g} s control steps" if dt_s else "control steps"
    binned = any(not r.bins.empty for r in learned)
    for name, metric, ylabel, title, from_zero in (
        ("fig3a_transport_reward", "transport_reward", r"Transportation reward $\sum_t R^m_{\mathrm{tran},t}$",
         f"(a) Transportation reward, M = {m} UAVs, B = {b} TBSs", False),
        ("fig3b_survival", "survival_steps", f"Survival (episode length) [{step}]",
         f"(b) Survival (episode length), M = {m} UAVs, B = {b} TBSs", True),
    ):
        check_not_mixed(curve_runs, name)
        curves = (binned_training_curves(learned, metric) if binned
                  else training_curves(learned, metric, smoothing_window))
        if curves.empty:
            if not learned:
                skipped[name] = f"no learned method at M={m}, B={b} (reference policies have no training curve)"
            else:
                skipped[name] = (f"no finished training flights at M={m}, B={b}: none of the {len(learned)} "
                                 "complete runs had a UAV-episode end during training (budget too short)")
            continue
        ref_agg = aggregate_final(final_values(refs, metric), by=("method",))
        fig_notes = [budget_note(curve_runs)]
        other = [r for r in runs if r not in curve_runs]
        if other:
            fig_notes.append(f"drawn at M = {m}, B = {b}, {_regime_words(curve_runs)}; left out "
                             f"{len(other)} runs at other settings or regimes")
        notes[name] = fig_notes
        t_max = _t_max_steps(curve_runs) if metric == "survival_steps" else None
        footer = fig_notes + provenance_lines(curve_runs, set_info, budget=False)
        figures[name] = plot_training_curves(curves, ylabel, title, references=ref_agg, y_from_zero=from_zero,
                                             notes=footer, y_max=t_max, binned=binned)

    m_c = _pick_value([r.num_uavs for r in runs], reference_uavs)
    at_m = [r for r in runs if r.num_uavs == m_c]
    regimes_c = sorted({r.cross_tier for r in at_m if r.cross_tier is not None})
    main_c = _in_regime(at_m, FIG3C_CROSS_TIER) if len(regimes_c) > 1 else at_m
    panels = [("fig3c_comm_reward_vs_tbs", main_c)]
    if len(regimes_c) > 1:
        panels.append((FIG3C_OTHER, _in_regime(at_m, not FIG3C_CROSS_TIER)))
    for name, sel in panels:
        check_not_mixed(sel, name, swept=("scenario.num_tbs",))
        agg_c = aggregate_final(final_values(sel, "comm_reward"), by=("method", "num_tbs"))
        if agg_c.empty:
            skipped[name] = "no evaluation rows with comm_reward"
            continue
        notes[name] = [budget_note(sel), _regime_words(sel),
                       *_sweep_notes([r for r in runs if r in sel or r.num_uavs != m_c], "num_uavs", m_c,
                                     "num_tbs", "M", "B", agg_c)]
        figures[name] = plot_sweep(
            agg_c, "num_tbs", "Number of TBSs $B$", r"Communication reward $\overline{\mathrm{WR}}$ [Mbps]",
            f"(c) Communication reward vs number of TBSs, M = {m_c} UAVs{_regime_title(sel)}",
            y_from_zero=True,
            notes=notes[name] + provenance_lines(sel, set_info, budget=False))
    b_d = _pick_value([r.num_tbs for r in runs], reference_tbs)
    sel_d = _prefer_regime([r for r in runs if r.num_tbs == b_d], DEFAULT_CROSS_TIER)
    check_not_mixed(sel_d, "fig3d_ho_prob_vs_uavs", swept=("scenario.num_uavs",))
    agg_d = aggregate_final(final_values(sel_d, "ho_prob"), by=("method", "num_uavs"))
    if agg_d.empty:
        skipped["fig3d_ho_prob_vs_uavs"] = "no evaluation rows with ho_prob"
    else:
        notes["fig3d_ho_prob_vs_uavs"] = [budget_note(sel_d),
                                          *_sweep_notes([r for r in runs if r in sel_d or r.num_tbs != b_d],
                                                        "num_tbs", b_d, "num_uavs", "B", "M", agg_d)]
        figures["fig3d_ho_prob_vs_uavs"] = plot_sweep(
            agg_d, "num_uavs", "Number of UAVs $M$", "Handover probability [handovers per control step]",
            f"(d) Handover probability vs number of UAVs, B = {b_d} TBSs", y_from_zero=True,
            notes=notes["fig3d_ho_prob_vs_uavs"] + provenance_lines(sel_d, set_info, budget=False),
            x_scale=m_scale, y_scale=ho_scale)
    return figures, skipped


def _regime_title(runs: Sequence[RunRecord]) -> str:
    values = sorted({r.cross_tier for r in runs if r.cross_tier is not None})
    if len(values) != 1:
        return ""
    return ", shared carrier" if values[0] else ", separate carriers"


def _regime_words(runs: Sequence[RunRecord]) -> str:
    values = sorted({r.cross_tier for r in runs if r.cross_tier is not None})
    return "radio: " + (regime_label(values[0]) if len(values) == 1 else "regime not recorded")


# --------------------------------------------------------------------------- entry point
def make_figures(dirs: Sequence[os.PathLike | str] | os.PathLike | str, out_dir: Optional[os.PathLike | str] = None,
                 smoothing_window: Optional[int] = None, reference_uavs: int = 20, reference_tbs: int = 4,
                 formats: Sequence[str] = ("png", "pdf"), dpi: int = 150, m_scale: str = "auto",
                 ho_scale: str = "auto") -> Dict[str, Path]:
    """Regenerate Fig. 3a-d, ``summary.csv`` and ``summary.md`` from run / multirun directories.

    Args:
        dirs: run directories, multirun directories, or folders above them.
        out_dir: where to write; default ``<first dir>/figures``.
        smoothing_window: moving-average window of the training curves [UAV-episodes]
            (None: 10 % of the shortest curve).
        reference_uavs, reference_tbs: see :func:`draw_figures`.
        formats: image formats, each written as ``<name>.<format>``.
        m_scale, ho_scale: the M and handover-probability axes of Fig. 3d (see :func:`draw_figures`).

    Returns:
        file name -> path of every file written (``fig3a_transport_reward.png``, …,
        ``summary.csv``, ``summary.md``, and ``problems.txt`` when jobs are missing/failed).

    Raises:
        AnalysisInputError: a directory is missing, empty or foreign, or no run is complete.
    """
    if smoothing_window is not None and int(smoothing_window) < 1:
        raise AnalysisInputError(f"smoothing_window={smoothing_window} must be >= 1 (UAV-episodes)")
    runset = load_runs(dirs)
    problems = runset.problems()
    for line in problems:
        log.warning("left out: %s", line)
    if not runset.complete:
        raise AnalysisInputError(f"no complete run to draw ({len(problems)} problems; first: {problems[0]})")
    first = Path(dirs if isinstance(dirs, (str, os.PathLike)) else dirs[0]).expanduser()
    from .results import is_results_set, read_set

    set_info = read_set(first) if is_results_set(first) else {}
    out = Path(out_dir).expanduser() if out_dir is not None else first / "figures"
    out.mkdir(parents=True, exist_ok=True)
    written: Dict[str, Path] = {}
    notes: Dict[str, List[str]] = {}
    figures, skipped = draw_figures(runset, smoothing_window, reference_uavs, reference_tbs, notes=notes,
                                    m_scale=m_scale, ho_scale=ho_scale, set_info=set_info)
    for name, fig in figures.items():
        for fmt in formats:
            path = out / f"{name}.{fmt}"
            fig.savefig(path, dpi=dpi)
            written[path.name] = path
    not_drawn = []
    for name, reason in skipped.items():  # not a job problem: listed apart from missing / failed jobs
        not_drawn.append(f"{name}: {reason}")
        log.warning("figure %s not drawn: %s", name, reason)
    failed = [r for r in runset.runs if r.status in ("failed", "incomplete")]
    table = _summary_by_regime(runset.complete, failed)
    written["summary.csv"] = out / "summary.csv"
    table.to_csv(written["summary.csv"], index=False)
    written["summary.md"] = out / "summary.md"
    note_lines = [f"{name}: {line}" for name, lines in notes.items() for line in lines]
    from .claims import claims_markdown
    from .convergence import convergence_markdown, convergence_table

    conv = convergence_table(runset.complete)
    written["convergence.csv"] = out / "convergence.csv"
    conv.to_csv(written["convergence.csv"], index=False)
    header = "## Provenance\n\n" + provenance_header(runset.complete, set_info)
    md = summary_markdown(table, problems, not_drawn, note_lines)
    title, rest = md.split("\n", 1)
    written["summary.md"].write_text(f"{title}\n\n{header}{rest}\n{convergence_markdown(conv)}")
    written["claims.md"] = out / "claims.md"
    written["claims.md"].write_text(claims_markdown(runset, header=header, num_uavs=reference_uavs,
                                                    num_tbs=reference_tbs))
    problems_path = out / "problems.txt"
    if problems:
        problems_path.write_text("\n".join(problems) + "\n")
        written["problems.txt"] = problems_path
    elif problems_path.exists():
        problems_path.unlink()  # stale list from an earlier call
    return written


def _summary_by_regime(runs: Sequence[RunRecord], failed: Sequence[RunRecord]) -> pd.DataFrame:
    """:func:`aggregate.summary_table` per radio regime, with a ``cross_tier`` column when the
    runs record it (a setting of two regimes is two rows, never one mean)."""
    regimes = sorted({r.cross_tier for r in [*runs, *failed]}, key=lambda v: (v is None, bool(v)))
    if regimes == [None]:
        return summary_table(runs, failed)
    tables = []
    for xt in regimes:
        t = summary_table([r for r in runs if r.cross_tier == xt], [r for r in failed if r.cross_tier == xt])
        t.insert(3, "cross_tier", "–" if xt is None else ("on" if xt else "off"))
        tables.append(t)
    return pd.concat(tables, ignore_index=True)


__all__: List[str] = ["make_figures", "draw_figures", "plot_training_curves", "plot_sweep", "FIGURE_NAMES",
                      "AnalysisInputError", "REFERENCE_METHODS", "interval_note"]
