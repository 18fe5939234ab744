# Seconds: for tests and CI.
profile: smoke
total_uav_steps: 2000
checkpoint_every_uav_steps: 1000
eval_seeds: [1000]
eval_duration_s: 5.0
steps_csv_every_s: 1.0
