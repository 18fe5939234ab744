"""The sim benchmark's record format and the bench targets (speed itself is reported, not asserted)."""

from __future__ import annotations

from hetnet_uav.bench_targets import Target, annotate, peak_rss_mb
from hetnet_uav.sim.bench import run


def test_bench_records_have_the_common_schema(capsys):
    recs = run(num_uavs=(2, 3), backends=("dyn",), seconds=0.05, breakdown=False)
    assert [(r["bench"], r["num_uavs"]) for r in recs] == [
        ("sim_step", 2), ("sim_step_cpu", 2), ("sim_peak_rss_mb", 2),
        ("sim_step", 3), ("sim_step_cpu", 3), ("sim_peak_rss_mb", 3)]
    for r in recs:
        assert set(r) == {"bench", "backend", "num_uavs", "value", "unit"}
        assert r["backend"] == "dyn" and r["value"] > 0
        assert r["unit"].startswith("MB" if r["bench"] == "sim_peak_rss_mb" else "drone-steps")
    rss = [r["value"] for r in recs if r["bench"] == "sim_peak_rss_mb"]
    assert rss[0] <= rss[1] <= peak_rss_mb()  # a process peak never falls


def test_sim_bench_scenarios_label_the_backend(capsys):
    recs = run(num_uavs=(2,), backends=("dyn",), seconds=0.02, breakdown=False, scenarios=("sparse",))
    assert {r["backend"] for r in recs} == {"dyn, sparse"}


def _rec(bench, m, value, backend="dyn"):
    return {"bench": bench, "backend": backend, "num_uavs": m, "value": value, "unit": "u"}


def test_targets_say_met_or_missed_beside_the_figure():
    targets = (Target("env_step_cpu", 1000, ">=", 100e3, "dyn"), Target("llm", 30, "<=", 10.0),
               Target("env_step_cpu", 3000, ">=", 101e3, "dyn", same_run_m=300))
    recs = annotate([_rec("env_step_cpu", 1000, 120e3), _rec("llm", 30, 12.5, "rule"),
                     _rec("env_step_cpu", 30, 5.0), _rec("env_step_cpu", 1000, 99e3, "pybullet")], targets)
    assert recs[0]["target"] == ">= 100k: met"
    assert recs[1]["target"] == "<= 10: MISSED"
    assert "target" not in recs[2] and "target" not in recs[3]  # other M, other backend
    # the same-run reference: M = 3000 against this run's M = 300, else the fallback
    same = annotate([_rec("env_step_cpu", 300, 250e3), _rec("env_step_cpu", 3000, 240e3)], targets)
    assert same[1]["target"] == ">= 250k (M = 300 here): MISSED"
    alone = annotate([_rec("env_step_cpu", 3000, 240e3, "dyn, sparse")], targets)
    assert alone[0]["target"] == ">= 101k (M = 300 in the issue): met"


def test_env_bench_reports_speed_split_and_peak_rss():
    from hetnet_uav.env.bench import run as env_run

    recs = env_run(num_uavs=(3,), steps=4)
    assert [r["bench"] for r in recs] == ["env_step", "env_step_cpu", "env_step_sim_us", "env_step_radio_us",
                                          "env_step_env_us", "env_peak_rss_mb"]
    assert recs[-1]["value"] > 0 and recs[-1]["unit"].startswith("MB")


def test_env_bench_with_several_m_adds_interleaved_best_windows():
    from hetnet_uav.bench_targets import TARGETS
    from hetnet_uav.env.bench import run as env_run

    recs = env_run(num_uavs=(3, 2), steps=10)
    best = [r for r in recs if r["bench"] == "env_step_cpu_best"]
    assert [r["num_uavs"] for r in best] == [2, 3] and all(r["value"] > 0 for r in best)
    assert "best of 5 interleaved windows of 2 steps" in best[0]["unit"]
    assert len(recs) == 2 * 6 + 2  # the sequential records of each M, then the interleaved ones
    flat = [t for t in TARGETS if t.same_run_m is not None]
    assert [(t.bench, t.num_uavs, t.same_run_m) for t in flat] == [("env_step_cpu_best", 3000, 300)]
