# @package _global_
# B = 3 TBSs (Fig. 3c sweeps B over 0 ... 8; Table I default B = 4). uav-hier train +exp=tbs3
scenario:
  num_tbs: 3
