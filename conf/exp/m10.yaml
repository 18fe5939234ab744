# @package _global_
# M = 10 UAVs (Table I sweeps M over {5, 10, 15, 20, 25, 30}). uav-hier train +exp=m10
scenario:
  num_uavs: 10
