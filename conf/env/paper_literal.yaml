# The paper-literal reward (eq. 7): R_tran = exp(-||x - x_target||) in metres (d_scale = 1 m),
# WR in raw Mbps, no progress shaping, no arrival term, no Warning-zone or approach penalty.
defaults:
  - default
  - _self_

reward:
  distance_scale_m: 1.0
  wr_scale_mbps: 1.0
  progress_weight: 0.0
  arrival_reward: 0.0
  proximity_penalty: 0.0
  approach_penalty: 0.0
