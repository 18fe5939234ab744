# @package _global_
# M = 15 UAVs (Table I sweeps M over {5, 10, 15, 20, 25, 30}). uav-hier train +exp=m15
scenario:
  num_uavs: 15
