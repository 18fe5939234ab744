# Minutes on a laptop.
profile: quick
total_uav_steps: 200000
checkpoint_every_uav_steps: 50000
eval_seeds: [1000, 1001, 1002]
eval_duration_s: 60.0
steps_csv_every_s: 1.0
