"""The sim benchmark's record format (speed itself is reported, not asserted)."""

from __future__ import annotations

from hetnet_uav.sim.bench import run


def test_bench_records_have_the_common_schema(capsys):
    recs = run(num_uavs=(2, 3), backends=("dyn",), seconds=0.05, breakdown=False)
    assert [(r["bench"], r["num_uavs"]) for r in recs] == [("sim_step", 2), ("sim_step_cpu", 2),
                                                           ("sim_step", 3), ("sim_step_cpu", 3)]
    for r in recs:
        assert set(r) == {"bench", "backend", "num_uavs", "value", "unit"}
        assert r["backend"] == "dyn" and r["value"] > 0 and r["unit"].startswith("drone-steps")
