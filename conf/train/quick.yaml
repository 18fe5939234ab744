# A short learning budget, the default (job times: docs/benchmarks.md, "Whole jobs").
profile: quick
total_uav_steps: 1000000
checkpoint_every_uav_steps: 250000
eval_seeds: [1000, 1001, 1002]
eval_duration_s: 60.0
steps_csv_every_s: 1.0
