# @package _global_
# M = 25 UAVs (Table I sweeps M over {5, 10, 15, 20, 25, 30}). uav-hier train +exp=m25
scenario:
  num_uavs: 25
