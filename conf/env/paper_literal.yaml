# The paper-literal reward: R_tran = exp(-||x - x_target||) in metres (d_scale = 1 m).
defaults:
  - default
  - _self_

reward:
  distance_scale_m: 1.0
