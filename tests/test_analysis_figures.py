"""Fig. 3a-d and summary tables from synthetic CSVs: the plotted series equal means computed here."""

from __future__ import annotations

import math
from statistics import NormalDist

import numpy as np
import pandas as pd
import pytest
from matplotlib.collections import PolyCollection

from hetnet_uav.analysis.figures import FIGURE_NAMES, draw_figures, make_figures
from hetnet_uav.analysis.loading import AnalysisInputError, load_runs
from hetnet_uav.analysis.stats import mean_ci, moving_average, t_quantile
from hetnet_uav.analysis.synthetic import episode_table, job_dirname, write_multirun, write_run

METHODS = ["ddqn", "envelope", "hier_llm"]


# --------------------------------------------------------------------------- statistics
def test_t_quantile_matches_closed_forms():
    for p in (0.9, 0.975, 0.995):
        assert t_quantile(p, 1) == pytest.approx(math.tan(math.pi * (p - 0.5)), rel=1e-9)  # Cauchy
        a = 2 * p - 1
        assert t_quantile(p, 2) == pytest.approx(a * math.sqrt(2 / (1 - a * a)), rel=1e-9)
    assert t_quantile(0.975, 1e7) == pytest.approx(NormalDist().inv_cdf(0.975), rel=1e-5)
    assert t_quantile(0.025, 5) == pytest.approx(-t_quantile(0.975, 5))
    with pytest.raises(ValueError, match="p="):
        t_quantile(1.0, 3)


def test_mean_ci_formula():
    v = [1.0, 4.0, 2.0, 7.0]
    n, mean = 4, sum(v) / 4
    s = math.sqrt(sum((x - mean) ** 2 for x in v) / (n - 1))
    a = 0.975
    m, half, k = mean_ci(v)
    assert (m, k) == (pytest.approx(mean), 4)
    assert half == pytest.approx(t_quantile(a, n - 1) * s / math.sqrt(n))
    assert math.isnan(mean_ci([3.0])[1]) and mean_ci([3.0])[0] == 3.0
    assert mean_ci([np.nan, 2.0, 4.0])[2] == 2


def test_moving_average_is_trailing():
    y = [3.0, 1.0, 4.0, 1.0, 5.0, 9.0]
    w = 3
    expected = [sum(y[max(0, k - w + 1):k + 1]) / len(y[max(0, k - w + 1):k + 1]) for k in range(len(y))]
    assert moving_average(y, w) == pytest.approx(expected)
    with pytest.raises(ValueError, match="window"):
        moving_average(y, 0)


# --------------------------------------------------------------------------- synthetic sweeps
def _curve(method_idx: int, seed: int, n: int) -> tuple:
    rng = np.random.default_rng(100 * method_idx + seed)
    transport = np.linspace(0, 1, n) * (method_idx + 1) + rng.normal(0, 0.2, n)
    survival = np.linspace(50, 1000, n) + rng.normal(0, 30, n)
    return transport, survival


def _eval(method_idx: int, seed: int, b: int, m: int) -> tuple:
    rng = np.random.default_rng(1000 + 100 * method_idx + 10 * seed + b + m)
    return rng.normal(10 + b + method_idx, 1.0, 12), rng.uniform(0, 0.02 * m / 5, 12)


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """3 methods x 3 seeds at (M=20, B in {0, 4}) and (M in {5, 20}, B = 4); curves of unequal length."""
    root = tmp_path_factory.mktemp("sweep")
    mr = write_multirun(root / "mr", {"method": ",".join(METHODS), "seed": "0,1,2"}, [])
    settings = [(20, 0), (20, 4), (5, 4)]
    for mi, method in enumerate(METHODS):
        for seed in range(3):
            for m, b in settings:
                n = 60 + 7 * seed
                transport, survival = _curve(mi, seed, n)
                comm, ho = _eval(mi, seed, b, m)
                kw = dict(method=method, seed=seed, num_uavs=m, num_tbs=b)
                ep = episode_table({"transport_reward": transport, "survival_steps": survival}, phase="train", **kw)
                ev = episode_table({"comm_reward": comm, "ho_prob": ho}, phase="eval", **kw)
                ov = [f"method={method}", f"seed={seed}"] if (m, b) == (20, 4) else \
                     [f"method={method}", f"seed={seed}", f"scenario.num_uavs={m}", f"scenario.num_tbs={b}"]
                write_run(mr / job_dirname(ov), episodes=ep, eval=ev, overrides=ov, **kw)
    return root / "mr"


def _line(fig, gid):
    lines = [ln for ln in fig.axes[0].get_lines() if ln.get_gid() == gid]
    assert len(lines) == 1, f"expected one line {gid}"
    return lines[0]


def _band(fig, gid):
    bands = [c for c in fig.axes[0].collections if c.get_gid() == gid]
    return bands[0] if bands else None


def test_training_curves_equal_seed_means_of_smoothed_curves(sweep):
    window = 5
    figures, skipped = draw_figures(load_runs(sweep), smoothing_window=window)
    assert set(figures) == set(FIGURE_NAMES) and not skipped
    for name, col in (("fig3a_transport_reward", 0), ("fig3b_survival", 1)):
        fig = figures[name]
        for mi, method in enumerate(METHODS):
            length = 60  # the shortest seed's number of UAV-episodes
            per_seed = []
            for seed in range(3):
                y = _curve(mi, seed, 60 + 7 * seed)[col][:length]
                per_seed.append([np.mean(y[max(0, k - window + 1):k + 1]) for k in range(length)])
            per_seed = np.array(per_seed)
            mean = per_seed.mean(axis=0)
            half = t_quantile(0.975, 2) * per_seed.std(axis=0, ddof=1) / math.sqrt(3)
            line = _line(fig, method)
            np.testing.assert_allclose(line.get_xdata(), np.arange(length))
            np.testing.assert_allclose(line.get_ydata(), mean, rtol=1e-10)
            band = _band(fig, f"{method}_ci")
            assert isinstance(band, PolyCollection)
            verts = band.get_paths()[0].vertices
            for k in (0, 17, length - 1):
                ys = verts[np.isclose(verts[:, 0], k), 1]
                assert ys.min() == pytest.approx(mean[k] - half[k]) and ys.max() == pytest.approx(mean[k] + half[k])
    assert "M = 20" in figures["fig3a_transport_reward"].axes[0].get_title()
    assert "0.05 s" in figures["fig3b_survival"].axes[0].get_ylabel()


def test_sweep_figures_equal_means_of_per_seed_eval_means(sweep):
    figures, _ = draw_figures(load_runs(sweep))
    for name, x_values, col, key in (("fig3c_comm_reward_vs_tbs", [0, 4], 0, "b"),
                                     ("fig3d_ho_prob_vs_uavs", [5, 20], 1, "m")):
        fig = figures[name]
        for mi, method in enumerate(METHODS):
            means, halves = [], []
            for x in x_values:
                m, b = (20, x) if key == "b" else (x, 4)
                per_seed = [np.mean(_eval(mi, seed, b, m)[col]) for seed in range(3)]
                means.append(np.mean(per_seed))
                halves.append(t_quantile(0.975, 2) * np.std(per_seed, ddof=1) / math.sqrt(3))
            line = _line(fig, method)
            np.testing.assert_allclose(line.get_xdata(), x_values)
            np.testing.assert_allclose(line.get_ydata(), means, rtol=1e-10)
            verts = _band(fig, f"{method}_ci").get_paths()[0].vertices
            for x, mean, half in zip(x_values, means, halves):
                ys = verts[np.isclose(verts[:, 0], x), 1]
                assert ys.min() == pytest.approx(mean - half) and ys.max() == pytest.approx(mean + half)
    assert figures["fig3c_comm_reward_vs_tbs"].axes[0].get_xlabel().startswith("Number of TBSs")
    assert "Mbps" in figures["fig3c_comm_reward_vs_tbs"].axes[0].get_ylabel()
    assert figures["fig3d_ho_prob_vs_uavs"].axes[0].get_xlabel().startswith("Number of UAVs")


def test_one_seed_draws_no_band(tmp_path):
    kw = dict(method="ddqn", seed=0, num_uavs=20, num_tbs=4)
    write_run(tmp_path / "run", episodes=episode_table({"transport_reward": np.arange(10.0)}, phase="train", **kw),
              eval=episode_table({"comm_reward": [1.0, 3.0]}, phase="eval", **kw), **kw)
    figures, _ = draw_figures(load_runs(tmp_path / "run"), smoothing_window=1)
    np.testing.assert_allclose(_line(figures["fig3a_transport_reward"], "ddqn").get_ydata(), np.arange(10.0))
    assert _band(figures["fig3a_transport_reward"], "ddqn_ci") is None
    assert _line(figures["fig3c_comm_reward_vs_tbs"], "ddqn").get_ydata() == pytest.approx([2.0])


def test_make_figures_writes_png_pdf_and_summary(sweep, tmp_path):
    out = make_figures([sweep], tmp_path / "figs", smoothing_window=3)
    for name in FIGURE_NAMES:
        for ext in ("png", "pdf"):
            path = out[f"{name}.{ext}"]
            assert path.is_file() and path.stat().st_size > 1000
    assert out["fig3a_transport_reward.png"].read_bytes()[:4] == b"\x89PNG"
    assert out["fig3a_transport_reward.pdf"].read_bytes()[:4] == b"%PDF"
    assert "problems.txt" not in out
    table = pd.read_csv(out["summary.csv"])
    assert len(table) == 3 * 3  # methods x settings
    row = table[(table.method == "envelope") & (table.num_uavs == 5) & (table.num_tbs == 4)].iloc[0]
    per_seed = [np.mean(_eval(1, seed, 4, 5)[1]) for seed in range(3)]
    assert row["ho_prob_mean"] == pytest.approx(np.mean(per_seed))
    assert row["ho_prob_ci95"] == pytest.approx(t_quantile(0.975, 2) * np.std(per_seed, ddof=1) / math.sqrt(3))
    assert row["n_seeds"] == 3
    md = out["summary.md"].read_text()
    assert "| Envelope MORL | 5 | 4 | 3 |" in md


def test_failed_and_missing_jobs_are_named_and_the_rest_is_drawn(tmp_path):
    mr = write_multirun(tmp_path / "mr", {"method": "ddqn,hier_llm", "seed": "0,1,2"}, ["train=smoke"])
    for method in ("ddqn", "hier_llm"):
        for seed in range(3):
            ov = [f"method={method}", f"seed={seed}", "train=smoke"]
            kw = dict(method=method, seed=seed, num_uavs=20, num_tbs=4, overrides=ov)
            ep = episode_table({"transport_reward": np.full(20, float(seed))}, phase="train",
                               **{k: v for k, v in kw.items() if k != "overrides"})
            ev = episode_table({"comm_reward": np.full(4, 10.0 + seed)}, phase="eval",
                               **{k: v for k, v in kw.items() if k != "overrides"})
            if (method, seed) == ("hier_llm", 1):
                write_run(mr / job_dirname(ov), episodes=ep, eval=None, status="failed", error="ValueError: bad", **kw)
            elif (method, seed) == ("hier_llm", 2):
                write_run(mr / job_dirname(ov), episodes=ep, eval=None, status=None, **kw)  # killed
            elif (method, seed) == ("ddqn", 2):
                continue  # never launched
            else:
                write_run(mr / job_dirname(ov), episodes=ep, eval=ev, **kw)
    runs = load_runs(mr)
    assert len(runs.complete) == 3
    problems = runs.problems()
    assert len(problems) == 3
    assert any(p.startswith("failed:") and "seed=1" in p and "ValueError: bad" in p for p in problems)
    assert any(p.startswith("incomplete:") and "seed=2" in p and "no eval.csv" in p for p in problems)
    assert any(p.startswith("missing:") and "method=ddqn" in p and "seed=2" in p for p in problems)
    out = make_figures(mr, formats=("png",))
    assert out["fig3c_comm_reward_vs_tbs.png"].parent == mr / "figures"
    assert "ValueError: bad" in out["problems.txt"].read_text()
    assert "Missing or failed jobs" in out["summary.md"].read_text()
    figures, _ = draw_figures(runs, smoothing_window=1)
    # hier_llm is drawn from its one complete seed (seed 0), ddqn from seeds 0 and 1
    assert _line(figures["fig3c_comm_reward_vs_tbs"], "hier_llm").get_ydata() == pytest.approx([10.0])
    assert _line(figures["fig3c_comm_reward_vs_tbs"], "ddqn").get_ydata() == pytest.approx([10.5])
    table = pd.read_csv(out["summary.csv"])
    assert table.set_index("method").loc["hier_llm", "n_failed"] == 2


def test_empty_eval_csv_is_incomplete_unless_the_job_completed(tmp_path):
    kw = dict(method="ddqn", seed=0, num_uavs=20, num_tbs=4)
    header_only = episode_table({"comm_reward": [1.0]}, phase="eval", **kw).iloc[:0]
    write_run(tmp_path / "killed", eval=header_only, status=None, **kw)
    write_run(tmp_path / "done", eval=header_only, status="completed", **{**kw, "seed": 1})
    write_run(tmp_path / "stopped", eval=None, status="interrupted", **{**kw, "seed": 2})
    status = {r.name: (r.status, r.reason) for r in load_runs(tmp_path).runs}
    assert status["killed"][0] == "incomplete" and "no rows yet" in status["killed"][1]
    assert status["done"][0] == "failed" and "eval_duration_s" in status["done"][1]
    assert status["stopped"][0] == "incomplete" and "interrupted" in status["stopped"][1]


def test_duplicate_seed_counts_once(tmp_path):
    kw = dict(method="ddqn", seed=0, num_uavs=20, num_tbs=4)
    for name, value in (("a", 1.0), ("b", 3.0)):
        write_run(tmp_path / name, eval=episode_table({"comm_reward": [value]}, phase="eval", **kw), **kw)
    runs = load_runs(tmp_path)
    assert len(runs.complete) == 1
    assert any(p.startswith("duplicate:") for p in runs.problems())


@pytest.mark.parametrize("case", ["empty", "foreign_hydra", "random_files", "absent", "all_failed"])
def test_unusable_directories_give_one_line_errors(tmp_path, case):
    d = tmp_path / "d"
    if case != "absent":
        d.mkdir()
    if case == "foreign_hydra":
        (d / ".hydra").mkdir()
        (d / ".hydra" / "config.yaml").write_text("model:\n  lr: 0.1\n")
    elif case == "random_files":
        (d / "notes.txt").write_text("hello")
        (d / "sub").mkdir()
    elif case == "all_failed":
        write_run(d / "job", method="ddqn", num_uavs=5, num_tbs=4, seed=0, eval=None, status="failed", error="boom")
    with pytest.raises(AnalysisInputError) as err:
        make_figures([d])
    msg = str(err.value)
    assert "\n" not in msg
    assert (str(d) in msg) if case != "all_failed" else msg.startswith("no complete run")
    expected = {"empty": "not a hetnet-uav run", "foreign_hydra": "method.name", "random_files": "not a hetnet-uav run",
                "absent": "no such directory", "all_failed": "boom"}[case]
    assert expected in msg


def test_bad_smoothing_window(sweep):
    with pytest.raises(AnalysisInputError, match="smoothing_window"):
        make_figures(sweep, smoothing_window=0)


def test_budget_named_and_naive_controller_kept_apart(tmp_path):
    """Every figure names the training budget; scripted without avoidance is its own reference
    (not a duplicate of scripted at the same M, B and seed)."""
    from hetnet_uav.analysis.figures import budget_note, make_figures
    from hetnet_uav.analysis.loading import load_runs
    from hetnet_uav.analysis.synthetic import write_run

    from hetnet_uav.analysis.synthetic import episode_table

    def tables(method):
        kw = dict(method=method, seed=0, num_uavs=20, num_tbs=4)
        return (episode_table({"transport_reward": np.arange(10.0)}, phase="train", **kw),
                episode_table({"comm_reward": [1.0, 3.0]}, phase="eval", **kw))

    eps, ev = tables("ddqn")
    write_run(tmp_path / "ddqn", method="ddqn", num_uavs=20, num_tbs=4, seed=0, episodes=eps, eval=ev,
              train={"total_uav_steps": 3000000, "profile": "paper"})
    for name, avoid, label in (("scripted", True, "scripted"), ("naive", False, "scripted_naive")):
        write_run(tmp_path / name, method="scripted", num_uavs=20, num_tbs=4, seed=0, eval=tables(label)[1],
                  method_extra={"reference": True, "avoid_neighbours": avoid},
                  train={"total_uav_steps": 1, "profile": "paper"})
    runs = load_runs([tmp_path])
    assert sorted(r.method for r in runs.complete) == ["ddqn", "scripted", "scripted_naive"]
    note = budget_note(runs.complete)
    assert note.startswith("training budget: 3,000,000 (paper)") and "references do not train" in note
    make_figures([tmp_path], tmp_path / "figs", formats=("png",))
    summary = (tmp_path / "figs" / "summary.md").read_text()
    assert "3,000,000" in summary and summary.count("(reference)") >= 2 and "– (no training)" in summary


def test_sweep_figure_says_where_the_budget_is_shorter_than_one_flight(tmp_path):
    """10^6 transitions at M = 1000 are 1,000 vector steps, less than a 1,200-step flight:
    Fig. 3d says so; at M = 30 (33,333 steps) it does not."""
    from hetnet_uav.analysis.figures import draw_figures, short_budget_note
    from hetnet_uav.analysis.loading import load_runs
    from hetnet_uav.analysis.synthetic import episode_table, write_run

    for m in (30, 1000):
        kw = dict(method="ddqn", seed=0, num_uavs=m, num_tbs=4)
        run = write_run(tmp_path / f"m{m}", episodes=episode_table({"ho_prob": [0.01] * 5}, phase="train", **kw),
                        eval=episode_table({"ho_prob": [0.01]}, phase="eval", **kw),
                        train={"total_uav_steps": 1_000_000, "profile": "quick"}, **kw)
        cfg_file = run / ".hydra" / "config.yaml"
        cfg_file.write_text(cfg_file.read_text().replace("scenario:", "scenario:\n  t_max_s: 60.0", 1))
    runs = load_runs([tmp_path]).complete
    assert short_budget_note(runs) == "budget shorter than one flight of T_max = 1200 steps at M = 1000 (1,000 steps per UAV)"
    assert short_budget_note([r for r in runs if r.num_uavs == 30]) is None
    notes: dict = {}
    figs, _ = draw_figures(load_runs([tmp_path]), notes=notes)
    assert "fig3d_ho_prob_vs_uavs" in figs
    assert any("M = 1000 (1,000 steps per UAV)" in n for n in notes["fig3d_ho_prob_vs_uavs"])


def test_survival_axis_and_bands_end_at_t_max(tmp_path):
    """Survival is bounded by T_max: a wide 2-seed band is clipped there and the axis ends at 1.05 T_max."""
    from hetnet_uav.analysis.figures import draw_figures
    from hetnet_uav.analysis.loading import load_runs
    from hetnet_uav.analysis.synthetic import episode_table, write_run

    for seed, level in ((0, 200.0), (1, 1200.0)):  # far apart: the t-band (t = 12.7) spans thousands of steps
        kw = dict(method="ddqn", seed=seed, num_uavs=20, num_tbs=4)
        surv = np.r_[np.full(50, level), [1200.0]]
        run = write_run(tmp_path / f"s{seed}", episodes=episode_table({"survival_steps": surv}, phase="train", **kw),
                        eval=episode_table({"survival_steps": [level]}, phase="eval", **kw), **kw)
        cfg_file = run / ".hydra" / "config.yaml"
        cfg_file.write_text(cfg_file.read_text().replace("scenario:", "scenario:\n  t_max_s: 60.0", 1))
    figs, _ = draw_figures(load_runs([tmp_path]))
    ax = figs["fig3b_survival"].axes[0]
    assert ax.get_ylim() == (0.0, pytest.approx(1.05 * 1200.0))
    band = next(c for c in ax.collections if c.get_gid() == "ddqn_ci")
    ys = np.concatenate([p.vertices[:, 1] for p in band.get_paths()])
    assert ys.max() <= 1200.0 + 1e-9 and ys.min() >= 0.0


def test_sweep_axis_keeps_a_negative_mean_in_view():
    """WR includes the handover penalty, so a random policy's communication reward can be < 0:
    the y-axis of Fig. 3c then reaches below 0 instead of cutting the line off."""
    import pandas as pd

    from hetnet_uav.analysis.figures import plot_sweep

    agg = pd.DataFrame({"method": ["ddqn", "ddqn", "random", "random"], "num_tbs": [0, 4, 0, 4],
                        "mean": [5.0, 20.0, 5.0, -1.6], "ci95": [np.nan] * 4, "n_seeds": [1] * 4})
    ax = plot_sweep(agg, "num_tbs", "B", "WR", "t", y_from_zero=True).axes[0]
    assert ax.get_ylim()[0] < -1.6
    agg["mean"] = agg["mean"].abs()
    assert plot_sweep(agg, "num_tbs", "B", "WR", "t", y_from_zero=True).axes[0].get_ylim()[0] == 0.0


# --------------------------------------------------------------------------- M axis beyond the paper
def _m_sweep(root, ms):
    """ddqn and scripted, 2 seeds, at B = 4 and each M in ``ms``; HO probability 0.001 * M."""
    for method in ("ddqn", "scripted"):
        for seed in (0, 1):
            for m in ms:
                kw = dict(method=method, seed=seed, num_uavs=m, num_tbs=4)
                ev = episode_table({"ho_prob": np.full(4, 0.001 * m + 0.01 * seed)}, phase="eval", **kw)
                ep = episode_table({"transport_reward": np.arange(10.0)}, phase="train", **kw)
                ov = [f"method={method}", f"seed={seed}", f"scenario.num_uavs={m}"]
                write_run(root / job_dirname(ov), episodes=ep, eval=ev, overrides=ov, **kw)
    return root


def test_fig3d_m_axis_is_log_beyond_a_decade_and_linear_for_the_paper(tmp_path):
    large = draw_figures(load_runs(_m_sweep(tmp_path / "large", [30, 100, 300, 1000])))[0]["fig3d_ho_prob_vs_uavs"]
    paper = draw_figures(load_runs(_m_sweep(tmp_path / "paper", [5, 10, 15, 20, 25, 30])))[0]["fig3d_ho_prob_vs_uavs"]
    ax = large.axes[0]
    assert ax.get_xscale() == "log" and "log scale" in ax.get_xlabel()
    np.testing.assert_allclose(ax.get_xticks(), [30, 100, 300, 1000])  # one tick per swept M, no minor ones
    assert [t.get_text() for t in ax.get_xticklabels()] == ["30", "100", "300", "1000"]
    assert len(ax.xaxis.get_minorticklocs()) == 0
    line = _line(large, "ddqn")
    np.testing.assert_allclose(line.get_xdata(), [30, 100, 300, 1000])
    np.testing.assert_allclose(line.get_ydata(), [0.001 * m + 0.005 for m in (30, 100, 300, 1000)])  # seed mean
    assert ax.get_yscale() == "linear"  # HO 0.03 ... 1.0: within two decades
    assert paper.axes[0].get_xscale() == "linear" and "log" not in paper.axes[0].get_xlabel()
    np.testing.assert_allclose(paper.axes[0].get_xticks(), [5, 10, 15, 20, 25, 30])
    forced = draw_figures(load_runs(tmp_path / "large"), m_scale="linear")[0]["fig3d_ho_prob_vs_uavs"]
    assert forced.axes[0].get_xscale() == "linear"
    forced = draw_figures(load_runs(tmp_path / "paper"), m_scale="log")[0]["fig3d_ho_prob_vs_uavs"]
    assert forced.axes[0].get_xscale() == "log"


def test_sweep_x_scale_rule():
    from hetnet_uav.analysis.figures import LOG_AXIS_SPAN, sweep_x_scale

    assert sweep_x_scale([30, 100, 300, 1000]) == "log"  # span 33
    assert sweep_x_scale([5, 10, 15, 20, 25, 30]) == "linear"  # span 6
    assert sweep_x_scale([10, 10 * LOG_AXIS_SPAN]) == "linear"  # exactly a decade: still linear
    assert sweep_x_scale([0, 2, 4, 8]) == "linear"  # Fig. 3c's B = 0 ... 8 can never be log
    assert sweep_x_scale([20]) == "linear" and sweep_x_scale([]) == "linear"
    with pytest.raises(ValueError, match="positive"):
        sweep_x_scale([0, 8], "log")
    with pytest.raises(ValueError, match="x_scale="):
        sweep_x_scale([1, 2], "logit")


def test_fig3d_ho_axis_is_log_when_the_random_reference_dwarfs_the_rest(tmp_path):
    """Random's 0.8 handovers per step beside ~0.002 would flatten every other line onto the
    axis; the auto rule draws the probability on a log axis (the lines keep their values)."""
    for method, ho in (("ddqn", 0.002), ("random", 0.8), ("hover_best_node", 0.0003)):
        for m in (30, 100, 300, 1000):
            kw = dict(method=method, seed=0, num_uavs=m, num_tbs=4)
            ev = episode_table({"ho_prob": np.full(4, ho)}, phase="eval", **kw)
            ep = episode_table({"transport_reward": np.arange(10.0)}, phase="train", **kw)
            ov = [f"method={method}", "seed=0", f"scenario.num_uavs={m}"]
            write_run(tmp_path / job_dirname(ov), episodes=ep, eval=ev, overrides=ov, **kw)
    fig = draw_figures(load_runs(tmp_path))[0]["fig3d_ho_prob_vs_uavs"]
    ax = fig.axes[0]
    assert ax.get_yscale() == "log" and "log scale" in ax.get_ylabel()
    np.testing.assert_allclose(_line(fig, "ddqn").get_ydata(), [0.002] * 4)
    lo, hi = ax.get_ylim()
    assert lo < 0.0003 and hi > 0.8  # every line inside the axis
    linear = draw_figures(load_runs(tmp_path), ho_scale="linear")[0]["fig3d_ho_prob_vs_uavs"]
    assert linear.axes[0].get_yscale() == "linear"


def test_sweep_y_scale_rule():
    from hetnet_uav.analysis.figures import LOG_Y_SPAN, sweep_y_scale

    assert sweep_y_scale([0.0003, 0.002, 0.8]) == "log"
    assert sweep_y_scale([0.01, 0.01 * LOG_Y_SPAN]) == "linear"  # exactly two decades: still linear
    assert sweep_y_scale([0.0, 0.002, 0.8]) == "linear"  # a zero mean cannot sit on a log axis
    assert sweep_y_scale([-1.6, 20.0]) == "linear" and sweep_y_scale([]) == "linear"
    assert sweep_y_scale([np.nan, 0.001, 0.5]) == "log"  # NaN (a missing cell) is ignored
    with pytest.raises(ValueError, match="positive"):
        sweep_y_scale([0.0, 1.0], "log")
    with pytest.raises(ValueError, match="y_scale="):
        sweep_y_scale([1, 2], "symlog")
