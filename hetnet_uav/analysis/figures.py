"""The paper's Fig. 3a-d and summary tables from run / multirun directories.

``make_figures(dirs, out_dir)`` writes, as PNG and PDF:

- ``fig3a_transport_reward``: training curve of Σ_t R_tran,t per UAV-episode (M = 20, B = 4);
- ``fig3b_survival``: training curve of the episode length in control steps (M = 20, B = 4);
- ``fig3c_comm_reward_vs_tbs``: evaluation communication reward (mean WR, Mbps) vs B;
- ``fig3d_ho_prob_vs_uavs``: evaluation handover probability vs M;

each per method, mean over seeds with a 95 % confidence band, plus ``summary.csv`` /
``summary.md`` (final metrics per method and setting) and ``problems.txt`` listing missing
or failed jobs (which are left out, never silently). Drawing uses matplotlib's object API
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

from .aggregate import (aggregate_final, final_values, method_label, method_sort_key, summary_markdown,
                        summary_table, training_curves)
from .loading import AnalysisInputError, RunRecord, RunSet, load_runs

log = logging.getLogger(__name__)

FIGURE_NAMES = ("fig3a_transport_reward", "fig3b_survival", "fig3c_comm_reward_vs_tbs", "fig3d_ho_prob_vs_uavs")

METHOD_STYLE = {
    "hier_llm": {"color": "tab:red", "marker": "o"},
    "ddqn": {"color": "tab:blue", "marker": "s"},
    "envelope": {"color": "tab:green", "marker": "^"},
    "edge_only": {"color": "tab:orange", "marker": "v"},
    "haps_only": {"color": "tab:purple", "marker": "D"},
}


def _style(method: str) -> dict:
    return METHOD_STYLE.get(method, {"color": "tab:gray", "marker": "x"})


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


def plot_training_curves(curves: pd.DataFrame, ylabel: str, title: str) -> Figure:
    """One line per method (``gid`` = method) and its CI band (``gid`` = method + ``_ci``).

    Args:
        curves: output of :func:`hetnet_uav.analysis.aggregate.training_curves`.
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
            ax.fill_between(x, mean - half, mean + half, color=st["color"], alpha=0.2, lw=0, gid=f"{method}_ci")
        n_seeds.append(int(c["n_seeds"].max()))
    window = int(curves["window"].iloc[0]) if len(curves) else 1
    ax.set_xlabel("UAV-episode (index in order of ending)")
    ax.set_ylabel(ylabel)
    ax.set_title(f"{title}\nmoving average over {window} UAV-episodes; band: 95 % CI over seeds", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return fig


def plot_sweep(agg: pd.DataFrame, x: str, xlabel: str, ylabel: str, title: str) -> Figure:
    """Mean vs ``x`` per method (``gid`` = method) with CI band (``gid`` = method + ``_ci``).

    Args:
        agg: output of :func:`hetnet_uav.analysis.aggregate.aggregate_final` grouped by
            ``method`` and ``x``.
    """
    fig, ax = _new_figure()
    for method in sorted(agg["method"].unique(), key=method_sort_key):
        a = agg[agg["method"] == method].sort_values(x)
        xs, mean, half = a[x].to_numpy(), a["mean"].to_numpy(), a["ci95"].to_numpy()
        st = _style(method)
        ax.plot(xs, mean, color=st["color"], marker=st["marker"], lw=1.5, gid=method,
                label=f"{method_label(method)} (n={int(a['n_seeds'].min())}–{int(a['n_seeds'].max())})"
                if a["n_seeds"].min() != a["n_seeds"].max() else f"{method_label(method)} (n={int(a['n_seeds'].max())})")
        if np.isfinite(half).any():
            if len(xs) > 1:
                ax.fill_between(xs, mean - half, mean + half, color=st["color"], alpha=0.2, lw=0, gid=f"{method}_ci")
            else:  # one point: an error bar
                ax.errorbar(xs, mean, yerr=half, color=st["color"], capsize=4, lw=1, gid=f"{method}_ci")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(f"{title}\nevaluation (greedy policy); band: 95 % CI over seeds", fontsize=9)
    values = sorted(agg[x].unique())
    if values:
        ax.set_xticks(values)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return fig


def draw_figures(runset: RunSet, smoothing_window: Optional[int] = None, reference_uavs: int = 20,
                 reference_tbs: int = 4) -> Tuple[Dict[str, Figure], Dict[str, str]]:
    """Draw Fig. 3a-d from the complete runs of ``runset``.

    Args:
        smoothing_window: moving-average window of the training curves [UAV-episodes];
            None = 10 % of the shortest curve (see :func:`aggregate.auto_window`).
        reference_uavs, reference_tbs: the setting of the training curves (paper: M = 20,
            B = 4), the M of Fig. 3c and the B of Fig. 3d; when absent from the data, the
            most common value is used and named in the title.

    Returns:
        ``(figures, skipped)``: name -> Figure for the figures with data, and name -> reason
        for those without.
    """
    runs = runset.complete
    figures: Dict[str, Figure] = {}
    skipped: Dict[str, str] = {}
    setting = _pick_setting(runs, reference_uavs, reference_tbs)
    if setting is None:
        return figures, {name: "no complete run" for name in FIGURE_NAMES}
    m, b = setting
    curve_runs = [r for r in runs if (r.num_uavs, r.num_tbs) == setting]
    dt_s = next((r.dt_s for r in curve_runs if np.isfinite(r.dt_s)), None)
    step = f"{dt_s:g} s control steps" if dt_s else "control steps"
    for name, metric, ylabel, title in (
        ("fig3a_transport_reward", "transport_reward", r"Transportation reward $\sum_t R^m_{\mathrm{tran},t}$",
         f"(a) Transportation reward, M = {m} UAVs, B = {b} TBSs"),
        ("fig3b_survival", "survival_steps", f"Survival (episode length) [{step}]",
         f"(b) Survival (episode length), M = {m} UAVs, B = {b} TBSs"),
    ):
        curves = training_curves(curve_runs, metric, smoothing_window)
        if curves.empty:
            skipped[name] = f"no training episodes at M={m}, B={b}"
            continue
        figures[name] = plot_training_curves(curves, ylabel, title)

    m_c = _pick_value([r.num_uavs for r in runs], reference_uavs)
    agg_c = aggregate_final(final_values([r for r in runs if r.num_uavs == m_c], "comm_reward"),
                            by=("method", "num_tbs"))
    if agg_c.empty:
        skipped["fig3c_comm_reward_vs_tbs"] = "no evaluation rows with comm_reward"
    else:
        figures["fig3c_comm_reward_vs_tbs"] = plot_sweep(
            agg_c, "num_tbs", "Number of TBSs $B$", r"Communication reward $\overline{\mathrm{WR}}$ [Mbps]",
            f"(c) Communication reward vs number of TBSs, M = {m_c} UAVs")
    b_d = _pick_value([r.num_tbs for r in runs], reference_tbs)
    agg_d = aggregate_final(final_values([r for r in runs if r.num_tbs == b_d], "ho_prob"),
                            by=("method", "num_uavs"))
    if agg_d.empty:
        skipped["fig3d_ho_prob_vs_uavs"] = "no evaluation rows with ho_prob"
    else:
        figures["fig3d_ho_prob_vs_uavs"] = plot_sweep(
            agg_d, "num_uavs", "Number of UAVs $M$", "Handover probability [handovers per control step]",
            f"(d) Handover probability vs number of UAVs, B = {b_d} TBSs")
    return figures, skipped


# --------------------------------------------------------------------------- entry point
def make_figures(dirs: Sequence[os.PathLike | str] | os.PathLike | str, out_dir: Optional[os.PathLike | str] = None,
                 smoothing_window: Optional[int] = None, reference_uavs: int = 20, reference_tbs: int = 4,
                 formats: Sequence[str] = ("png", "pdf"), dpi: int = 150) -> Dict[str, Path]:
    """Regenerate Fig. 3a-d, ``summary.csv`` and ``summary.md`` from run / multirun directories.

    Args:
        dirs: run directories, multirun directories, or folders above them.
        out_dir: where to write; default ``<first dir>/figures``.
        smoothing_window: moving-average window of the training curves [UAV-episodes]
            (None: 10 % of the shortest curve).
        reference_uavs, reference_tbs: see :func:`draw_figures`.
        formats: image formats, each written as ``<name>.<format>``.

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
    out = Path(out_dir).expanduser() if out_dir is not None else first / "figures"
    out.mkdir(parents=True, exist_ok=True)
    written: Dict[str, Path] = {}
    figures, skipped = draw_figures(runset, smoothing_window, reference_uavs, reference_tbs)
    for name, fig in figures.items():
        for fmt in formats:
            path = out / f"{name}.{fmt}"
            fig.savefig(path, dpi=dpi)
            written[path.name] = path
    for name, reason in skipped.items():
        problems.append(f"figure {name} not drawn: {reason}")
        log.warning("figure %s not drawn: %s", name, reason)
    failed = [r for r in runset.runs if r.status in ("failed", "incomplete")]
    table = summary_table(runset.complete, failed)
    written["summary.csv"] = out / "summary.csv"
    table.to_csv(written["summary.csv"], index=False)
    written["summary.md"] = out / "summary.md"
    written["summary.md"].write_text(summary_markdown(table, problems))
    problems_path = out / "problems.txt"
    if problems:
        problems_path.write_text("\n".join(problems) + "\n")
        written["problems.txt"] = problems_path
    elif problems_path.exists():
        problems_path.unlink()  # stale list from an earlier call
    return written


__all__: List[str] = ["make_figures", "draw_figures", "plot_training_curves", "plot_sweep", "FIGURE_NAMES",
                      "AnalysisInputError"]
