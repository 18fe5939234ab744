# The scale of the paper's Fig. 3 (thousands of UAV-episodes).
profile: paper
total_uav_steps: 3000000   # ~2,550 UAV-episodes at M = 20; job times: docs/benchmarks.md
checkpoint_every_uav_steps: 250000
eval_seeds: [1000, 1001, 1002, 1003, 1004]
eval_duration_s: 120.0
steps_csv_every_s: 1.0
