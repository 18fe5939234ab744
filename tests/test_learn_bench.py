"""The train benchmark returns well-formed records (numbers are printed, never asserted)."""

from hetnet_uav.learn.bench import run


def test_bench_records_shape():
    records = run(num_uavs=3, num_tbs=1, methods=("ddqn",), uav_steps=300)
    names = [r["bench"] for r in records]
    assert names[0] == "env_only_uav_steps_per_s"
    assert {"learn_uav_steps_per_s", "learn_over_env_time", "gradient_step_ms", "paper_run_estimate"} <= set(names)
    for r in records:
        assert set(r) == {"bench", "backend", "num_uavs", "value", "unit"}
        assert r["num_uavs"] == 3 and r["value"] > 0
    by = {r["bench"]: r["value"] for r in records}
    # The ratio is the env-only rate over the learning rate.
    assert abs(by["learn_over_env_time"] - by["env_only_uav_steps_per_s"] / by["learn_uav_steps_per_s"]) < 1e-9
