# @package _global_
# B = 0 TBSs (Fig. 3c sweeps B over 0 ... 8; Table I default B = 4). uav-hier train +exp=tbs0
scenario:
  num_tbs: 0
