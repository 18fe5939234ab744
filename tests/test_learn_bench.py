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


def test_bench_splits_the_learning_time():
    """Gradient, env and the rest add up to the learning wall time; the gradient steps timed
    are the configured replay ratio's (one per 20 UAV transitions, at least one per update)."""
    records = run(num_uavs=(3, 40), num_tbs=1, methods=("ddqn",), uav_steps=320)
    for m in (3, 40):
        by = {r["bench"]: r for r in records if r["num_uavs"] == m}
        shares = [by[f"learn_time_share_{k}"]["value"] for k in ("gradient", "env", "other")]
        assert abs(sum(shares) - 100.0) < 1e-6 and all(0 <= v <= 100 for v in shares)
        # train_freq = 4 vector steps per update: M = 3 -> 1 step per update; M = 40 -> 8 per update
        per_update = max(1, round(4 * m / 20))
        updates = -(-max(320, 8 * m) // (4 * m))  # SB3 rounds up to whole rollouts
        assert f"({per_update * updates} steps over" in by["learn_time_share_gradient"]["unit"]
