"""Results sets (exporter, loader), run keys with the radio regime, mixed-config refusal,
provenance, the convergence check and the claim verdicts (issue 32)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from hetnet_uav.analysis import claims, convergence, results
from hetnet_uav.analysis.figures import FIG3C_OTHER, draw_figures, make_figures
from hetnet_uav.analysis.loading import load_runs
from hetnet_uav.analysis.regimes import MixedRunsError, check_not_mixed
from hetnet_uav.analysis.synthetic import episode_table, write_run


def _episodes(values, global_step, method="ddqn", seed=0, m=20, b=4):
    t = episode_table(
        {"transport_reward": values, "survival_steps": np.full(len(values), 40.0)},
        method=method,
        seed=seed,
        num_uavs=m,
        num_tbs=b,
        phase="train",
    )
    t["global_step"] = global_step
    return t


def _eval(value, n=4, method="ddqn", seed=0, m=20, b=4, comm=5.0, ho=0.01, survival=1100.0):
    return episode_table(
        {
            "transport_reward": np.full(n, value),
            "comm_reward": np.full(n, comm),
            "ho_prob": np.full(n, ho),
            "survival_steps": np.full(n, survival),
        },
        method=method,
        seed=seed,
        num_uavs=m,
        num_tbs=b,
        phase="eval",
    )


def _run(
    tmp_path,
    name,
    method="ddqn",
    m=20,
    b=4,
    seed=0,
    xt=False,
    value=1.0,
    budget=2000,
    dt_s=0.05,
    episodes=None,
    **eval_kw,
):
    cfg = {"radio": {"cross_tier_interference": xt}, "scenario": {"t_max_s": 60.0}}
    reference = method in ("random", "scripted", "hover_best_node")
    train = {"total_uav_steps": budget, "profile": "smoke"}
    return write_run(
        tmp_path / name,
        method=method,
        num_uavs=m,
        num_tbs=b,
        seed=seed,
        episodes=episodes,
        eval=_eval(value, method=method, seed=seed, m=m, b=b, **eval_kw),
        dt_s=dt_s,
        train=train,
        method_extra={"reference": reference},
        config_extra=cfg,
    )


def test_learning_curve_bins_by_training_progress():
    # budget 100 vector steps, 4 bins: global_step 10, 20 -> bin 0; 60 -> bin 2; 100 (the end) -> bin 3
    ep = _episodes([1.0, 3.0, 10.0, 7.0], [10, 20, 60, 100])
    bins = results.learning_curve_bins(ep, budget_vector_steps=100, bins=4)
    assert list(bins["count"]) == [2, 0, 1, 1]
    assert bins["transport_reward_mean"].iloc[0] == pytest.approx(2.0)
    assert np.isnan(bins["transport_reward_mean"].iloc[1])
    assert list(bins["transport_reward_mean"].iloc[2:]) == [10.0, 7.0]
    assert list(bins["progress"]) == [0.125, 0.375, 0.625, 0.875]


def test_export_run_writes_a_compact_entry_that_loads_like_the_run(tmp_path):
    # budget 2000 UAV transitions at M = 20: 100 vector steps; 50 bins of 2 vector steps each
    ep = _episodes(np.arange(10, dtype=float), np.arange(10) * 10 + 5)
    rd = _run(tmp_path, "run", value=2.5, episodes=ep)
    (rd / "provenance.json").write_text(
        json.dumps({"commit": "abc123", "overrides": ["method=ddqn"], "finished": "2026-12-24T01:00:00Z"})
    )
    entry = results.export_run(rd, tmp_path / "set" / "runs" / "ddqn_k", key="ddqn_k")
    assert sorted(p.name for p in entry.iterdir()) == sorted(results.ENTRY_FILES)
    meta = json.loads((entry / "meta.json").read_text())
    assert meta["complete"] is True and meta["provenance"]["commit"] == "abc123" and meta["key"] == "ddqn_k"
    curve = pd.read_csv(entry / "curve.csv")
    assert len(curve) == results.CURVE_BINS and curve["count"].sum() == 10
    # global_step 5 -> progress 0.05 -> bin 2 (of 50); its one row has transport reward 0
    assert curve.loc[2, "count"] == 1 and curve.loc[2, "transport_reward_mean"] == 0.0
    ev = pd.read_csv(entry / "eval.csv")
    assert list(ev.columns) == [c for c in results.EVAL_COLUMNS if c in ev.columns]
    assert "final_dist_m" not in ev.columns and ev["transport_reward"].tolist() == [2.5] * 4
    results.write_set(
        tmp_path / "set", {"name": "set", "command": "uav-hier reproduce smoke", "jobs": ["ddqn_k", "x"]}
    )
    rs = load_runs(tmp_path / "set")
    (rec,) = rs.complete
    assert rec.method == "ddqn" and rec.cross_tier is False and rec.provenance["commit"] == "abc123"
    assert rec.bins["count"].sum() == 10
    assert rs.missing == [f"{tmp_path / 'set'}: x"]


def test_export_refuses_an_unfinished_run(tmp_path):
    rd = write_run(tmp_path / "r", method="ddqn", num_uavs=5, num_tbs=4, seed=0, eval=None, status=None)
    with pytest.raises(results.AnalysisInputError, match="not exported: incomplete"):
        results.export_run(rd, tmp_path / "e")


def test_run_key_separates_radio_regimes(tmp_path):
    # the same (method, M, B, seed) in both regimes: two runs, not one duplicate (issue 32's key bug)
    _run(tmp_path, "a", xt=False, value=1.0)
    _run(tmp_path, "b", xt=True, value=2.0)
    rs = load_runs(tmp_path)
    assert len(rs.complete) == 2 and not [r for r in rs.runs if r.status == "duplicate"]


def test_fig3c_draws_each_regime_from_its_own_runs(tmp_path):
    for b, comm_x, comm_s in ((0, 9.0, 9.0), (2, 1.0, 12.0), (4, 5.0, 20.0)):
        _run(tmp_path, f"x{b}", b=b, xt=True, comm=comm_x)
        _run(tmp_path, f"s{b}", b=b, xt=False, comm=comm_s)
    figs, _ = draw_figures(load_runs(tmp_path))
    assert {"fig3c_comm_reward_vs_tbs", FIG3C_OTHER} <= set(figs)
    main = next(ln for ln in figs["fig3c_comm_reward_vs_tbs"].axes[0].get_lines() if ln.get_gid() == "ddqn")
    other = next(ln for ln in figs[FIG3C_OTHER].axes[0].get_lines() if ln.get_gid() == "ddqn")
    assert list(main.get_ydata()) == [9.0, 1.0, 5.0]  # shared carrier: the paper's regime
    assert list(other.get_ydata()) == [9.0, 12.0, 20.0]


def test_a_figure_refuses_to_mix_configs(tmp_path):
    _run(tmp_path, "s0", seed=0, dt_s=0.05)
    _run(tmp_path, "s1", seed=1, dt_s=0.02)
    runs = load_runs(tmp_path).complete
    with pytest.raises(MixedRunsError) as err:
        check_not_mixed(runs, "fig3a_transport_reward")
    msg = str(err.value)
    assert "\n" not in msg and "physics.dt_s" in msg and "runs of ddqn" in msg
    with pytest.raises(MixedRunsError, match="physics.dt_s"):
        make_figures(tmp_path, tmp_path / "out")
    # the swept key and the seed may differ; methods may differ in their budget
    _run(tmp_path / "ok", "a", seed=0, b=0)
    _run(tmp_path / "ok", "b", seed=1, b=4)
    _run(tmp_path / "ok", "c", method="random", budget=999)
    ok = load_runs(tmp_path / "ok").complete
    check_not_mixed([r for r in ok if r.method == "ddqn"], "fig3c", swept=("scenario.num_tbs",))
    check_not_mixed([r for r in ok if r.num_tbs == 4], "fig3a")
    with pytest.raises(MixedRunsError, match="scenario.num_tbs"):
        check_not_mixed([r for r in ok if r.method == "ddqn"], "fig3a")


def test_provenance_in_summary_header_and_figure_footer(tmp_path):
    for seed in (0, 1):
        rd = _run(tmp_path / "set" / "src", f"r{seed}", seed=seed, value=1.0 + seed)
        (rd / "provenance.json").write_text(
            json.dumps(
                {
                    "commit": "0123456789abcdef",
                    "set_command": "uav-hier reproduce quick",
                    "finished": f"2026-12-2{seed + 1}T10:00:00Z",
                    "overrides": [],
                }
            )
        )
        results.export_run(rd, tmp_path / "set" / "runs" / f"r{seed}")
    results.write_set(tmp_path / "set", {"name": "set", "command": "uav-hier reproduce quick", "jobs": []})
    import shutil

    shutil.rmtree(tmp_path / "set" / "src")  # no run directory needed
    out = make_figures(tmp_path / "set", tmp_path / "fig")
    md = out["summary.md"].read_text()
    assert "- commit: `0123456789`" in md and "- command: `uav-hier reproduce quick`" in md
    assert "- runs finished: 2026-12-21 to 2026-12-22" in md and "- seeds: 0, 1 (2)" in md
    assert "2,000 UAV transitions per learned run (smoke)" in md
    figs, _ = draw_figures(load_runs(tmp_path / "set"), set_info={"command": "x"})
    footer = "\n".join(t.get_text() for t in figs["fig3d_ho_prob_vs_uavs"].texts)
    assert "commit 0123456789" in footer and "uav-hier reproduce quick" in footer and "seeds 0, 1" in footer
    assert "claims.md" in out


def test_last_third_change_recovers_a_known_slope():
    # bins rising by 0.3 per unit progress: the change across the last third is 0.1; a flat curve gives 0
    progress = (np.arange(30) + 0.5) / 30
    bins = pd.DataFrame(
        {
            "bin": np.arange(30),
            "progress": progress,
            "count": 5,
            "transport_reward_mean": 2.0 + 0.3 * progress,
        }
    )
    change, half, level, k = convergence.last_third_change(bins, "transport_reward")
    assert k == 10 and change == pytest.approx(0.1) and half == pytest.approx(0.0, abs=1e-9)
    assert level == pytest.approx(2.0 + 0.3 * progress[20:].mean())


def _curve_run(tmp_path, name, seed, slope):
    n = 200
    gs = np.linspace(1, 100, n)  # budget 2000 at M = 20: 100 vector steps
    rng = np.random.default_rng(seed)
    ep = _episodes(10.0 + slope * gs / 100 + rng.normal(0, 0.01, n), gs, seed=seed)
    return _run(tmp_path, name, seed=seed, episodes=ep)


def test_convergence_flags_a_curve_still_rising(tmp_path):
    for s in (0, 1, 2):
        _curve_run(tmp_path / "rising", f"r{s}", s, slope=6.0)  # +2 over the last third, 18 % of the level
        _curve_run(tmp_path / "flat", f"r{s}", s, slope=0.0)
    rising = convergence.convergence_table(
        load_runs(tmp_path / "rising").complete, metrics=("transport_reward",)
    )
    flat = convergence.convergence_table(load_runs(tmp_path / "flat").complete, metrics=("transport_reward",))
    assert rising["change"].iloc[0] == pytest.approx(2.0, abs=0.05) and not rising["flat"].iloc[0]
    assert rising["verdict"].iloc[0] == "not flat: still rising"
    assert flat["flat"].iloc[0] and abs(flat["change"].iloc[0]) < 0.05
    assert "not flat: still rising" in convergence.convergence_markdown(rising)


def test_claim_verdicts_from_intervals(tmp_path):
    # hier_llm 10 +- small, ddqn 5 +- small: separable -> reproduced; edge_only overlaps hier_llm
    for s in (0, 1, 2):
        _run(tmp_path, f"h{s}", method="hier_llm", seed=s, value=10.0 + 0.1 * s, survival=1150.0, ho=0.001)
        _run(
            tmp_path,
            f"d{s}",
            method="ddqn",
            seed=s,
            value=5.0 + 0.1 * s,
            survival=300.0 + s,
            ho=0.01 + 0.001 * s,
        )
        _run(tmp_path, f"e{s}", method="edge_only", seed=s, value=9.0 + s, ho=0.002 + 0.001 * s)
        _run(tmp_path, f"a{s}", method="haps_only", seed=s, value=12.0 + 0.1 * s, ho=0.005)
    # the other radio regime at the same setting never enters the default-regime claims or tables
    _run(tmp_path, "hx", method="hier_llm", seed=0, xt=True, value=100.0)
    got = {c.claim: c for c in claims.paper_claims(load_runs(tmp_path))}
    assert got["hier_llm above edge_only in transport reward (M = 20, B = 4)"].verdict == claims.NOT_SEPARABLE
    assert (
        got["hier_llm above haps_only in transport reward (M = 20, B = 4)"].verdict == claims.NOT_REPRODUCED
    )
    assert got["hier_llm ends with the highest transport reward"].verdict == claims.NOT_REPRODUCED
    assert got["DDQN crashes earlier than hier_llm (shorter survival)"].verdict == claims.REPRODUCED
    near = next(c for k, c in got.items() if k.startswith("hier_llm survives near T_max"))
    assert near.verdict == claims.REPRODUCED and "1080" in near.numbers  # 0.9 x 1200 steps
    assert got["hier_llm has the lowest HO probability over the M grid"].verdict == claims.NOT_SEPARABLE
    hh = "hier_llm 10.1 ± 0.25 (n=3)"  # mean 10.1, t(0.975, 2) * 0.1 / sqrt(3) = 0.248
    assert hh in got["hier_llm ends with the highest transport reward"].numbers
    table = claims.claims_table_markdown(list(got.values()))
    assert table.splitlines()[0].startswith("| Fig. | paper claim | verdict |") and "**reproduced**" in table
    abl = claims.claims_markdown(load_runs(tmp_path)).split("## Ablations")[1]
    assert "| Hierarchical LLM (proposed) | 10.1 ± 0.25 (n=3) |" in abl


def test_claims_fig3c_dip_and_recovery(tmp_path):
    for s in (0, 1):
        for b, comm in ((0, 20.0), (1, 4.0), (2, 6.0), (4, 15.0)):
            _run(tmp_path, f"h{b}_{s}", method="hier_llm", b=b, seed=s, xt=True, comm=comm + 0.1 * s)
    got = {c.claim: c for c in claims.paper_claims(load_runs(tmp_path))}
    dip = next(c for k, c in got.items() if k.startswith("hier_llm's comm reward dips"))
    assert dip.verdict == claims.REPRODUCED and "dip B = 1" in dip.numbers and "(B = 4)" in dip.numbers


def test_uav_hier_figures_refuses_mixed_runs_in_one_line(tmp_path, capsys):
    from hetnet_uav.cli.main import main

    _run(tmp_path, "s0", seed=0, xt=False)
    _run(tmp_path, "s1", seed=1, xt=False, dt_s=0.02)
    assert main(["figures", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "refusing to mix runs" in err[0] and "physics.dt_s" in err[0]
